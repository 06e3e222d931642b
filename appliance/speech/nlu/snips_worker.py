# ruff: noqa: UP031
"""Runs the real snips-nlu 0.20.2 for the ``snips`` engine, inside its own Python 3.7/3.8 venv.

This file is executed by that interpreter (``.venv-snips/bin/python snips_worker.py``), never
imported by the appliance, so it uses only Python 3.7 syntax and the standard library besides
snips_nlu. Protocol: one JSON object per line on stdin, one JSON reply per line on stdout.

    {"cmd": "train", "dataset_path": P, "resources_dir": D, "seed": N}
        -> {"ok": true, "train_s": T, "versions": {...}}
    {"cmd": "parse", "texts": [...]}
        -> {"ok": true, "results": [{"intent": name_or_null, "probability": p}, ...]}
Any failure -> {"ok": false, "error": "..."}; the process then keeps serving.
"""

import json
import platform
import sys
import time
import traceback


def _versions():
    import numpy
    import sklearn
    import snips_nlu

    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "snips_nlu": snips_nlu.__version__,
        "numpy": numpy.__version__,
        "scikit_learn": sklearn.__version__,
    }


class Worker:
    def __init__(self):
        self.engine = None

    def train(self, request):
        from snips_nlu import SnipsNLUEngine
        from snips_nlu.dataset import Dataset
        from snips_nlu.default_configs import CONFIG_EN
        from snips_nlu.resources import load_resources

        started = time.perf_counter()
        with open(request["dataset_path"], encoding="utf8") as fh:
            dataset = Dataset.from_yaml_files("en", [fh]).json
        resources = load_resources(request["resources_dir"])
        engine = SnipsNLUEngine(
            config=CONFIG_EN, random_state=int(request["seed"]), resources=resources
        )
        engine.fit(dataset)
        self.engine = engine
        return {"ok": True, "train_s": time.perf_counter() - started, "versions": _versions()}

    def parse(self, request):
        if self.engine is None:
            return {"ok": False, "error": "not trained"}
        results = []
        for text in request["texts"]:
            parsed = self.engine.parse(text)["intent"]
            results.append(
                {"intent": parsed["intentName"], "probability": float(parsed["probability"])}
            )
        return {"ok": True, "results": results}


def main():
    import logging
    import warnings

    warnings.simplefilter("ignore")
    logging.disable(logging.WARNING)
    worker = Worker()
    out = sys.stdout
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            request = json.loads(line)
            command = request.get("cmd")
            if command == "train":
                reply = worker.train(request)
            elif command == "parse":
                reply = worker.parse(request)
            elif command == "versions":
                reply = {"ok": True, "versions": _versions()}
            else:
                reply = {"ok": False, "error": "unknown command %r" % (command,)}
        except Exception as exc:  # reported to the client, which raises it
            reply = {
                "ok": False,
                "error": "%s: %s" % (type(exc).__name__, exc),
                "traceback": traceback.format_exc(),
            }
        out.write(json.dumps(reply) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
