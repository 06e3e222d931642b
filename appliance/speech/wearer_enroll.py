"""From a finished enrollment session to a sealed wearer profile.

1. The takes' features (each take as recorded plus its augmented copies, the background's
   slices as "none"), through the appliance's own front end.
2. (Takes the generic model heard as another command were flagged and re-prompted by the
   session's take check; the report lists them.)
3. The report: the last take of every command and of the negatives is held back, a model is
   fitted on the rest, and generic vs adapted are scored on the held-back takes.
4. The profile's model is fitted on every kept take, and the folder is written atomically.
"""

from __future__ import annotations

import csv
import logging
import time
from collections.abc import Iterator, Sequence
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


def _held_back(items: Sequence[TakeFeatures]) -> set[str]:
    """The last take of every command with at least two, and the last negative."""
    by_label: dict[str, list[str]] = {}
    for it in items:
        group = it.take.label if it.take.label.startswith("wake:") else "negative"
        by_label.setdefault(group, []).append(it.take.key)
    return {keys[-1] for keys in by_label.values() if len(keys) >= 2}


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
    intents = set(generic.intents)
    have = {t.label.split(":", 1)[1] for t in session.takes if t.label.startswith("wake:")}
    if intents - have:
        raise EnrollmentError("no usable take of " + ", ".join(sorted(intents - have))
                              + ": record those commands again (the previous profile stays)")
    items, bg = featurize(session, models, seed)
    kept = items
    flagged = [k for k, r in session.refused if r.startswith("sounded like")]
    t_feat = time.process_time() - t0
    held = _held_back(kept)
    fit_items = [it for it in kept if it.take.key not in held]
    test_items = [it for it in kept if it.take.key in held]
    x_fit, y_fit = _stack(fit_items, bg)
    trial = fit_wearer_model(generic, bank, x_fit, y_fit, wearer=wearer)
    report = {
        "wearer": wearer,
        "takes": len(session.takes), "flagged": flagged,
        "refused_attempts": [{"take": k, "reason": r} for k, r in session.refused],
        "missing": session.missing,
        "held_back": sorted(held),
        "held_back_generic": score(generic, test_items),
        "held_back_adapted": score(trial.model, test_items),
    }
    x_all, y_all = _stack(kept, bg)
    final = fit_wearer_model(generic, bank, x_all, y_all, wearer=wearer)
    report["thresholds"] = final.report["thresholds"]
    report["wake_threshold"] = final.report["wake_threshold"]
    report["cpu_s"] = {"features": round(t_feat, 2),
                       "total": round(time.process_time() - t0, 2)}
    return final, report, kept


def take_events(pipeline: Any, samples: np.ndarray) -> Iterator[Any]:
    """A take through the whole pipeline, with 0.5 s of silence either side (as a live
    command has), from a reset: its utterance events, each as the recogniser finishes it."""
    from appliance.speech.capture import ArraySource

    pipeline.reset()
    pad = np.zeros(8000, np.int16)
    yield from pipeline.process(ArraySource(np.concatenate([pad, samples, pad])).frames())


def score_default_engine(pipeline: Any, session: Session, keys: set[str]) -> dict[str, Any]:
    """The held-back takes through the whole pipeline of the generic default engine (the one
    that runs without a profile): the "before" a wearer compares the profile with."""
    cmd = correct = neg = fired = 0
    for take in session.takes:
        if take.key not in keys:
            continue
        got = [e.intent for e in take_events(pipeline, take.samples) if e.intent]
        if take.label.startswith("wake:"):
            cmd += 1
            correct += got == [take.label.split(":", 1)[1]]
        else:
            neg += 1
            fired += bool(got)
    return {"engine": pipeline.engine, "commands": cmd, "correct": correct,
            "negatives": neg, "fired": fired}


def _utterance_states(pipeline: Any, samples: np.ndarray) -> np.ndarray | None:
    """Whisper's encoder states of the take's longest utterance, cut by the same endpointer
    as at run time (so a template starts and ends where a live command does)."""
    states = []
    for _ in take_events(pipeline, samples):
        result = getattr(pipeline.recognizer, "last_result", None)
        if result is not None and result.encoded is not None:
            states.append(result.encoded)
    return max(states, key=len) if states else None


def take_states(pipeline: Any, session: Session) -> dict[str, np.ndarray]:
    """Whisper's encoder states of every take that gave an utterance, by take key: made once
    per enrollment, for the report's templates and the profile's."""
    out = {}
    for take in session.takes:
        states = _utterance_states(pipeline, take.samples)
        if states is None or not MIN_FRAMES <= len(states) <= MAX_FRAMES:
            log.info("enroll: take %s gave no utterance to Whisper: not a template", take.key)
            continue
        out[take.key] = states
    return out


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


def write_into(folder: Path, session: Session, adapted: Adapted, report: dict[str, Any],
               templates: WearerTemplates | None = None) -> dict[str, Any]:
    """The ``build`` step of ``write_profile``: model, takes and report into ``folder``."""
    import json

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
    r = profile.report
    g, a = r.get("held_back_generic", {}), r.get("held_back_adapted", {})
    d = r.get("held_back_default") or {}
    dp = r.get("held_back_default_profile") or {}
    created = profile.meta.get("created_at")
    default = (f"; default engine ({d.get('engine')}) heard {d.get('correct')}/"
               f"{d.get('commands')}, fired on {d.get('fired')}" if d else "")
    if dp:
        default += (f" -> with the wearer's templates heard {dp.get('correct')}/"
                    f"{dp.get('commands')}, fired on {dp.get('fired')}")
    return (f"{profile.name}: {r.get('takes', '?')} takes, created {created}; "
            f"held-back commands heard generic {g.get('correct', '?')}/{g.get('commands', '?')}"
            f" -> adapted {a.get('correct', '?')}/{a.get('commands', '?')}, negatives fired "
            f"{g.get('fired', '?')} -> {a.get('fired', '?')} of {a.get('negatives', '?')}"
            f"{default}")
