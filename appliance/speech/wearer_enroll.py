"""From a finished enrollment session to a sealed wearer profile.

With the default whisper engine (``whisper_profile``):
1. Every kept take through the generic pipeline once (``TakeRuns``: the take check already
   ran the command takes during the session, so only the negatives are new work).
2. The report: the last take of every command and of the negatives is held back; the
   generic engine, and the engine with templates of the other takes, are scored on them.
3. The profile's templates are every take's encoder states.

For the embedding and fusion engines (``adapt_session``; with whisper too when asked):
1. The takes' features (each take as recorded plus its augmented copies, the background's
   slices as "none"), through the appliance's own front end.
2. The report: a model is fitted on all but the held-back takes, and generic vs adapted are
   scored on them.
3. The profile's model is fitted on every kept take.

Either way the folder is written atomically (``wearer_profile.write_profile``).
"""

from __future__ import annotations

import csv
import hashlib
import logging
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from appliance.speech.adaptation import (
    Adapted,
    Take,
    background_clips,
    classify,
    fit_wearer_model,
    take_features,
    take_variants,
)
from appliance.speech.capture import write_wav
from appliance.speech.command_model import CommandModel, load_command_model
from appliance.speech.enrollment import Session
from appliance.speech.speech_embedding import FrontEndModels, shared_models
from appliance.speech.training.anchor_bank import AnchorBank, load_anchor_bank
from appliance.speech.wearer_profile import MODEL_DIR, REPORT_FILE, TAKES_DIR, WearerProfile
from appliance.speech.wearer_templates import (
    MAX_FRAMES,
    MIN_FRAMES,
    NONE_LABEL,
    TEMPLATES_FILE,
    WearerTemplates,
)

log = logging.getLogger(__name__)


class EnrollmentError(RuntimeError):
    """Enrollment cannot make a profile (too few usable takes): one line; nothing changed."""


@dataclass(frozen=True)
class TakeFeatures:
    take: Take
    features: np.ndarray  # (copies, FEATURE_DIM): the take itself first


def featurize(session: Session, models: FrontEndModels, seed: int
              ) -> tuple[list[TakeFeatures], np.ndarray]:
    rng = np.random.default_rng(seed)
    background = session.background if session.background.size else None
    out = [TakeFeatures(t, take_features(models, take_variants(t.samples, background, rng)))
           for t in session.takes]
    # No background (or under 1 s of it): background_clips gives none, take_features (0, dim).
    return out, take_features(models, background_clips(session.background, rng))


def _stack(items: Sequence[TakeFeatures], bg: np.ndarray) -> tuple[np.ndarray, list[str]]:
    xs = [it.features for it in items] + [bg]
    labels = [it.take.label for it in items for _ in range(len(it.features))]
    labels += ["none"] * len(bg)
    return np.concatenate(xs), labels


def _held_back(takes: Sequence[Take]) -> set[str]:
    """The last take of every command with at least two, and the last negative."""
    by_label: dict[str, list[str]] = {}
    for t in takes:
        group = t.label if t.label.startswith("wake:") else "negative"
        by_label.setdefault(group, []).append(t.key)
    return {keys[-1] for keys in by_label.values() if len(keys) >= 2}


def session_report(session: Session, wearer: str, intents: Iterable[str] | None = None
                   ) -> dict[str, Any]:
    """What every profile's report has: the takes, what was refused or flagged, and which
    takes are held back. Refuses (``EnrollmentError``) a session without a usable take of
    every intent (``intents``, default the script's commands), before any work."""
    if intents is None:
        intents = {s.intent for s in session.steps if s.intent}
    have = {t.label.split(":", 1)[1] for t in session.takes if t.label.startswith("wake:")}
    if missing := set(intents) - have:
        raise EnrollmentError("no usable take of " + ", ".join(sorted(missing))
                              + ": record those commands again (the previous profile stays)")
    return {
        "wearer": wearer,
        "takes": len(session.takes),
        "flagged": [k for k, r in session.refused if r.startswith("sounded like")],
        "refused_attempts": [{"take": k, "reason": r} for k, r in session.refused],
        "missing": session.missing,
        "held_back": sorted(_held_back(session.takes)),
    }


def score(model: CommandModel, items: Sequence[TakeFeatures]) -> dict[str, Any]:
    """Held-back takes as recorded: commands heard right, negatives that fired a command."""
    if not items:
        return {"commands": 0, "correct": 0, "negatives": 0, "fired": 0}
    got = classify(model, np.stack([it.features[0] for it in items]))
    cmd = [(it, g) for it, g in zip(items, got, strict=True) if it.take.label.startswith("wake:")]
    neg = [(it, g) for it, g in zip(items, got, strict=True)
           if not it.take.label.startswith("wake:")]
    return {"commands": len(cmd), "correct": sum(g == it.take.label for it, g in cmd),
            "negatives": len(neg), "fired": sum(g.startswith("wake:") for _, g in neg),
            "heard": {it.take.key: g for it, g in zip(items, got, strict=True)}}


def adapt_session(session: Session, wearer: str, *, generic: CommandModel | None = None,
                  bank: AnchorBank | None = None, models: FrontEndModels | None = None,
                  seed: int = 0) -> tuple[Adapted, dict[str, Any], list[TakeFeatures]]:
    t0 = time.process_time()
    generic = generic or load_command_model()
    bank = bank or load_anchor_bank()
    models = models or shared_models()
    report = session_report(session, wearer, generic.intents)
    items, bg = featurize(session, models, seed)
    t_feat = time.process_time() - t0
    held = set(report["held_back"])
    fit_items = [it for it in items if it.take.key not in held]
    test_items = [it for it in items if it.take.key in held]
    x_fit, y_fit = _stack(fit_items, bg)
    trial = fit_wearer_model(generic, bank, x_fit, y_fit, wearer=wearer)
    report["held_back_generic"] = score(generic, test_items)
    report["held_back_adapted"] = score(trial.model, test_items)
    x_all, y_all = _stack(items, bg)
    final = fit_wearer_model(generic, bank, x_all, y_all, wearer=wearer)
    report["thresholds"] = final.report["thresholds"]
    report["wake_threshold"] = final.report["wake_threshold"]
    report["cpu_s"] = {"features": round(t_feat, 2),
                       "total": round(time.process_time() - t0, 2)}
    return final, report, items


def take_events(pipeline: Any, samples: np.ndarray) -> Iterator[Any]:
    """A take through the whole pipeline, with 0.5 s of silence either side (as a live
    command has), from a reset: its utterance events, each as the recogniser finishes it."""
    from appliance.speech.capture import ArraySource

    pipeline.reset()
    pad = np.zeros(8000, np.int16)
    yield from pipeline.process(ArraySource(np.concatenate([pad, samples, pad])).frames())


@dataclass(frozen=True)
class TakeRun:
    """What the pipeline made of one take: the intents it fired with their confidence, and
    for whisper the encoder states of the take's longest utterance (None without one)."""

    fired: tuple[tuple[str, float], ...]
    states: np.ndarray | None


class TakeRuns:
    """Each take through one pipeline once, remembered by its audio.

    Why: on a Pi 4 a take through Whisper is most of a second of CPU, and the take check
    (during the session), the report's "before" row and the templates all need the same
    run. The pipeline must stay as it is while this is used (no templates set on its
    recogniser): ``run`` refuses otherwise rather than mix two engines' answers.
    """

    def __init__(self, pipeline: Any) -> None:
        self.pipeline = pipeline
        self._runs: dict[bytes, TakeRun] = {}
        self.computed = 0  # runs actually made (the rest came from memory)

    def run(self, samples: np.ndarray) -> TakeRun:
        if getattr(self.pipeline.recognizer, "templates", None) is not None:
            raise RuntimeError("TakeRuns: the pipeline has templates set; its runs would "
                               "not be the generic engine's")
        key = hashlib.sha256(np.ascontiguousarray(samples).tobytes()).digest()
        if key not in self._runs:
            self._runs[key] = run_take(self.pipeline, samples)
            self.computed += 1
        return self._runs[key]


def run_take(pipeline: Any, samples: np.ndarray) -> TakeRun:
    fired, states = [], []
    for event in take_events(pipeline, samples):
        if event.intent:
            fired.append((event.intent, float(event.confidence)))
        result = getattr(pipeline.recognizer, "last_result", None)
        encoded = getattr(result, "encoded", None)
        if encoded is not None:
            states.append(encoded)
    # The longest utterance: cut by the same endpointer as at run time, so a template
    # starts and ends where a live command does.
    return TakeRun(tuple(fired), max(states, key=len) if states else None)


def _tally(session: Session, keys: set[str], fired_of: Any, engine: str) -> dict[str, Any]:
    cmd = correct = neg = fired = 0
    for take in session.takes:
        if take.key not in keys:
            continue
        got = fired_of(take.samples)
        if take.label.startswith("wake:"):
            cmd += 1
            correct += got == [take.label.split(":", 1)[1]]
        else:
            neg += 1
            fired += bool(got)
    return {"engine": engine, "commands": cmd, "correct": correct, "negatives": neg,
            "fired": fired}


def score_default_engine(runs: TakeRuns, session: Session, keys: set[str]) -> dict[str, Any]:
    """The held-back takes through the whole pipeline of the generic default engine (the one
    that runs without a profile): the "before" a wearer compares the profile with."""
    return _tally(session, keys, lambda x: [i for i, _ in runs.run(x).fired],
                  runs.pipeline.engine)


def score_with_templates(pipeline: Any, templates: WearerTemplates | None, session: Session,
                         keys: set[str]) -> dict[str, Any]:
    """The held-back takes through the whisper pipeline with ``templates`` (of the other
    takes) as its second opinion: the "after". The recogniser is left without templates."""
    recognizer = pipeline.recognizer
    recognizer.templates = templates
    try:
        return _tally(session, keys, lambda x: [i for i, _ in run_take(pipeline, x).fired],
                      pipeline.engine)
    finally:
        recognizer.templates = None


def take_states(runs: TakeRuns, session: Session) -> dict[str, np.ndarray]:
    """Whisper's encoder states of every take that gave an utterance, by take key."""
    out = {}
    for take in session.takes:
        states = runs.run(take.samples).states
        if states is None or not MIN_FRAMES <= len(states) <= MAX_FRAMES:
            log.info("enroll: take %s gave no utterance to Whisper: not a template", take.key)
            continue
        out[take.key] = states
    return out


def whisper_profile(runs: TakeRuns, session: Session, report: dict[str, Any]
                    ) -> WearerTemplates | None:
    """The whisper engine's part of a profile: the report's before/after rows on the
    held-back takes (``held_back_default``, ``held_back_default_profile``) and the templates
    of every take, which are returned (None when no take gave an utterance)."""
    t0 = time.process_time()
    computed = runs.computed
    held = set(report["held_back"])
    report["held_back_default"] = score_default_engine(runs, session, held)
    states = take_states(runs, session)
    sha = runs.pipeline.recognizer.model.weights_sha256
    report["held_back_default_profile"] = score_with_templates(
        runs.pipeline, whisper_templates(session, states, sha, frozenset(held)), session, held)
    cpu = report.setdefault("cpu_s", {})
    cpu["templates"] = round(time.process_time() - t0, 2)
    cpu["templates_take_runs"] = runs.computed - computed
    cpu["total"] = round(cpu.get("total", 0.0) + cpu["templates"], 2)
    return whisper_templates(session, states, sha)


def whisper_templates(session: Session, states: dict[str, np.ndarray], weights_sha256: str,
                      skip: frozenset[str] = frozenset()) -> WearerTemplates | None:
    """The takes (but ``skip``) as the whisper engine's templates: commands under their
    intent, every negative as "none". None when no take gave an utterance."""
    texts = {step.key: step.text for step in session.steps}
    kept = [t for t in session.takes if t.key in states and t.key not in skip]
    if not kept:
        return None
    return WearerTemplates(
        [states[t.key] for t in kept],
        [t.label.split(":", 1)[1] if t.label.startswith("wake:") else NONE_LABEL
         for t in kept],
        [texts.get(t.key, "") for t in kept], weights_sha256)


def profile_parts(session: Session, wearer: str, runs: TakeRuns | None, *,
                  fit_model: bool = False
                  ) -> tuple[Adapted | None, dict[str, Any], WearerTemplates | None]:
    """Everything after the session: the embedding model (``fit_model``, or when there are
    no whisper runs to make templates from), else only the common report; then, with
    ``runs`` of the whisper engine, its report rows and templates. ``report["cpu_s"]``
    has the CPU time of each part."""
    adapted = templates = None
    if fit_model or runs is None:
        adapted, report, _ = adapt_session(session, wearer)
    else:
        report = session_report(session, wearer)
    if runs is not None:
        templates = whisper_profile(runs, session, report)
    return adapted, report, templates


def write_into(folder: Path, session: Session, adapted: Adapted | None,
               report: dict[str, Any], templates: WearerTemplates | None = None
               ) -> dict[str, Any]:
    """The ``build`` step of ``write_profile``: model and/or templates, takes and report into
    ``folder``. A profile has at least one of the two (else it would adapt nothing)."""
    import json

    if adapted is None and templates is None:
        raise EnrollmentError("nothing to adapt: no take gave Whisper an utterance and no "
                              "embedding model was fitted (the previous profile stays)")
    if adapted is not None:
        adapted.model.save(folder / MODEL_DIR)
    if templates is not None:
        templates.save(folder / TEMPLATES_FILE)
    takes = folder / TAKES_DIR
    takes.mkdir(mode=0o700)
    rows = []
    if session.background.size:
        write_wav(takes / "background.wav", session.background)
        rows.append(("background.wav", "background", "none"))
    for t in session.takes:
        write_wav(takes / f"{t.key}.wav", t.samples)
        rows.append((f"{t.key}.wav", t.key, t.label))
    with (takes / "takes.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["wav", "key", "label"])
        w.writerows(rows)
    (folder / REPORT_FILE).write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    return {"report": {k: report[k] for k in ("takes", "held_back_generic",
                                              "held_back_adapted", "held_back_default",
                                              "held_back_default_profile", "cpu_s")
                       if k in report}}


def summary_line(profile: WearerProfile) -> str:
    """One line per profile for ``exovoice wearer list``: the before/after figures of the
    parts the profile has (Whisper templates, an embedding model, or both)."""
    r = profile.report
    parts = [f"{profile.name}: {r.get('takes', '?')} takes, created "
             f"{profile.meta.get('created_at')}"]
    d, dp = r.get("held_back_default") or {}, r.get("held_back_default_profile") or {}
    if d:
        text = (f"held-back commands heard by the default engine ({d.get('engine')}) "
                f"{d.get('correct')}/{d.get('commands')}, negatives fired {d.get('fired')}")
        if dp:
            text += (f" -> with the wearer's templates {dp.get('correct')}/"
                     f"{dp.get('commands')}, fired {dp.get('fired')}")
        parts.append(text + f" of {d.get('negatives')}")
    g, a = r.get("held_back_generic") or {}, r.get("held_back_adapted") or {}
    if g and a:
        parts.append(f"embedding model generic {g.get('correct')}/{g.get('commands')} -> "
                     f"adapted {a.get('correct')}/{a.get('commands')}, negatives fired "
                     f"{g.get('fired')} -> {a.get('fired')} of {a.get('negatives')}")
    return "; ".join(parts)
