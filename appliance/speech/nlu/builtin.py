"""The built-in intent parser: Snips NLU 0.20's decision procedure on current scikit-learn.

Why not just use Snips: snips-nlu 0.20.2 (2020) installs only on CPython 3.7/3.8 x86_64 and
needs numpy < 1.24, so it cannot run on the appliance's Python 3.11 or on the Pi. This module
re-implements what Snips' default English engine does for a dataset without slots:

1. Lookup (``LookupIntentParser``, ``ignore_stop_words=True``): every training phrase, tokenised,
   stop words dropped and lower-cased, is a key of a dictionary; a phrase that maps to two
   intents is dropped as ambiguous. An input whose cleaned form is a key gets that intent with
   probability 1.0.
2. Otherwise logistic regression (``LogRegIntentClassifier``): each intent is augmented to at
   least 20 phrases by cycling a shuffled copy; a None class is added, made of pseudo-phrases
   cut from the noise text (5 x the mean number of phrases per intent, lengths drawn from a
   normal distribution fitted to the phrase lengths); features are word tf-idf over the
   normalised text, kept when the chi-squared p-value against the classes is below 0.4; the
   classifier is SGD with log loss, L2 penalty ``alpha = 1 / (4 (N + 5 mean))`` and balanced
   class weights; class probabilities are one-vs-rest sigmoids, and the best one wins (the
   None class means "no command").

The random draws (phrase shuffles, noise lengths, SGD seeds) are taken from one
``numpy.random.RandomState(seed)`` in the same order as Snips takes them, so training is
deterministic and close to Snips' own (the parity test measures how close).

Added on top of Snips: ``parse`` applies ``acceptance.AcceptanceRule`` (probability times
known-word coverage, then a threshold), because Snips returns the arg-max even when it is weak
and so turns ordinary sentences into commands. ``decide`` is Snips' decision alone.

Training happens only when the shipped fitted-model file (``fitted.py``) was not fitted on
exactly this dataset, so a normal start imports neither scikit-learn nor SciPy.
Parsing does not call scikit-learn (its input validation alone costs ~0.5 ms per call): the
fitted vocabulary, idf weights and coefficients are copied into plain Python structures.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import cycle
from pathlib import Path

import numpy as np

from appliance.speech.nlu.acceptance import AcceptanceRule
from appliance.speech.nlu.dataset import Dataset
from appliance.speech.nlu.fitted import (
    SHIPPED_PATH,
    FittedModel,
    FittedModelError,
    StaleFittedModel,
    load_fitted,
    training_key,
)
from appliance.speech.nlu.resources import LanguageResources, load_language_resources
from appliance.speech.nlu.result import NluResult
from appliance.speech.nlu.text import normalize, tokenize_light

log = logging.getLogger(__name__)

ENGINE_NAME = "builtin"

# Snips 0.20 default English configuration (default_configs/config_en.py).
MIN_UTTERANCES_PER_INTENT = 20
NOISE_FACTOR = 5
PVALUE_THRESHOLD = 0.4
NOISE_REWEIGHT_FACTOR = 1.0
SGD_MAX_ITER = 1000
SGD_TOL = 1e-3
DEFAULT_SEED = 0


@dataclass(frozen=True)
class TrainingReport:
    """What training produced, for logs and the benchmark."""

    train_s: float
    n_lookup_keys: int
    n_features: int
    n_training_rows: int
    n_noise_rows: int
    source: str = "trained"  # or "fitted file" (see fitted.py)


def lookup_key(text: str, stop_words: frozenset[str]) -> str:
    """Snips' ``LookupIntentParser._preprocess_text``: tokens minus stop words, lower-cased."""
    return " ".join(t for t in tokenize_light(text) if normalize(t) not in stop_words).lower()


def _noise_phrases(
    noise: Sequence[str],
    mean_length: float,
    std_length: float,
    count: int,
    rng: np.random.RandomState,
) -> list[str]:
    """Snips' ``get_noise_it``: consecutive runs of noise words, normally distributed lengths."""
    words: Iterator[str] = cycle(noise)
    phrases = []
    for _ in range(count):
        length = int(rng.normal(mean_length, std_length))
        phrases.append(" ".join(next(words) for _ in range(length)))
    return phrases


def build_training_rows(
    dataset: Dataset, resources: LanguageResources, rng: np.random.RandomState
) -> tuple[list[str], list[int], list[str | None]]:
    """Augmented phrases and classes as Snips' ``build_training_data`` makes them.

    Returns (texts, class index per text, intent name per class index with None last).
    """
    names = sorted(dataset.intents)
    texts: list[str] = []
    classes: list[int] = []
    for index, name in enumerate(names):
        phrases = dataset.intents[name]
        order = rng.permutation(len(phrases))
        shuffled = cycle([phrases[i] for i in order])
        for _ in range(max(MIN_UTTERANCES_PER_INTENT, len(phrases))):
            texts.append((next(shuffled).strip() + " ").lower())
            classes.append(index)
    noise_class = len(names)
    avg_per_intent = len(texts) / float(len(names))
    noise_count = min(int(NOISE_FACTOR * avg_per_intent), len(resources.noise))
    lengths = [len(tokenize_light(t)) for t in texts]
    noise = _noise_phrases(
        resources.noise, float(np.mean(lengths)), float(np.std(lengths)), noise_count, rng
    )
    texts.extend(noise)
    classes.extend([noise_class] * len(noise))
    class_names: list[str | None] = [*names, None]
    if not noise:
        class_names = list(names)
    return texts, classes, class_names


class BuiltinIntentParser:
    """Lookup, then one-vs-rest logistic regression with a None class, then a threshold."""

    engine = ENGINE_NAME

    def __init__(
        self,
        dataset: Dataset,
        threshold: float,
        resources: LanguageResources | None = None,
        seed: int = DEFAULT_SEED,
        fitted_path: Path | None = SHIPPED_PATH,
    ) -> None:
        """Use the fitted-model file when it was fitted on exactly this dataset, else train.

        ``fitted_path=None`` always trains: the parity test and the tool that writes the
        file need the real training.
        """
        self.dataset = dataset
        self.resources = resources or load_language_resources()
        self.acceptance = AcceptanceRule.for_dataset(dataset, self.resources.stop_words, threshold)
        self.seed = seed
        self._lookup: dict[str, str] = {}
        self._vocabulary: dict[str, int] = {}
        self._idf: list[float] = []
        self._coef_columns: list[tuple[float, ...]] = []
        self._intercept: tuple[float, ...] = ()
        self._class_names: list[str | None] = []
        self.key = training_key(dataset, self.resources, seed)
        loaded = None
        if fitted_path is not None:
            loaded = self._load(fitted_path)
        self.report = loaded or self._fit()

    def _load(self, path: Path) -> TrainingReport | None:
        started = time.perf_counter()
        try:
            model = load_fitted(path, self.key)
        except StaleFittedModel as exc:
            log.info("NLU: fitted model %s not used (%s); training", path, exc)
            return None
        except FittedModelError as exc:
            log.warning("NLU: fitted model %s refused (%s); training instead", path, exc)
            return None
        self._lookup = dict(model.lookup)
        self._vocabulary = dict(model.vocabulary)
        self._idf = list(model.idf)
        self._coef_columns = list(model.coef_columns)
        self._intercept = model.intercept
        self._class_names = list(model.class_names)
        return TrainingReport(train_s=time.perf_counter() - started,
                              n_lookup_keys=len(self._lookup),
                              n_features=len(self._vocabulary), n_training_rows=0,
                              n_noise_rows=0, source="fitted file")

    def fitted(self) -> FittedModel:
        """The state parsing uses, for ``fitted.py`` to write."""
        return FittedModel(key=self.key, lookup=dict(self._lookup),
                           vocabulary=dict(self._vocabulary), idf=tuple(self._idf),
                           coef_columns=tuple(self._coef_columns), intercept=self._intercept,
                           class_names=tuple(self._class_names))

    # -- training -------------------------------------------------------------------------
    def _fit(self) -> TrainingReport:
        started = time.perf_counter()
        self._fit_lookup()
        # One RandomState feeds the shuffles, the noise lengths and then the SGD seeds, in
        # that order, as the shared random state of a Snips engine does.
        rng = np.random.RandomState(self.seed)
        texts, classes, class_names = build_training_rows(self.dataset, self.resources, rng)
        self._class_names = class_names
        n_features = self._fit_classifier(texts, classes, rng)
        return TrainingReport(
            train_s=time.perf_counter() - started,
            n_lookup_keys=len(self._lookup),
            n_features=n_features,
            n_training_rows=len(texts),
            n_noise_rows=classes.count(len(class_names) - 1) if None in class_names else 0,
        )

    def _fit_lookup(self) -> None:
        ambiguous: set[str] = set()
        for name in sorted(self.dataset.intents):
            for phrase in self.dataset.intents[name]:
                key = lookup_key(phrase, self.resources.stop_words)
                if key in self._lookup and self._lookup[key] != name:
                    ambiguous.add(key)
                else:
                    self._lookup[key] = name
        for key in ambiguous:
            self._lookup.pop(key)

    def _fit_classifier(
        self, texts: list[str], classes: list[int], rng: np.random.RandomState
    ) -> int:
        from sklearn.feature_extraction.text import TfidfVectorizer
        from sklearn.feature_selection import chi2
        from sklearn.linear_model import SGDClassifier
        from sklearn.utils import compute_class_weight

        y = np.asarray(classes)
        n_classes = len(self._class_names)
        if n_classes < 2:
            raise ValueError("the classifier needs at least two classes (an intent and noise)")
        normalised = [normalize(t) for t in texts]
        vectorizer = TfidfVectorizer(tokenizer=tokenize_light, token_pattern=None, lowercase=True)
        x_all = vectorizer.fit_transform(normalised)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # constant features give nan p-values
            _, pvalues = chi2(x_all, y)
        selected = {i for i, p in enumerate(pvalues) if p < PVALUE_THRESHOLD}
        if not selected:
            selected = {i for i, p in enumerate(pvalues) if p == np.nanmin(pvalues)}
        full_vocab: dict[str, int] = vectorizer.vocabulary_
        kept = sorted((term, idx) for term, idx in full_vocab.items() if idx in selected)
        idf_all = vectorizer.idf_
        self._vocabulary = {term: new for new, (term, _) in enumerate(kept)}
        self._idf = [float(idf_all[old]) for _, old in kept]
        x = self._featurise_matrix(normalised)

        total = sum(len(v) for v in self.dataset.intents.values())
        mean = total / len(self.dataset.intents)
        alpha = 1.0 / (4 * (total + 5 * mean))
        weights = compute_class_weight("balanced", classes=np.arange(n_classes), y=y)
        if self._class_names[-1] is None:
            weights[-1] *= NOISE_REWEIGHT_FACTOR
        classifier = SGDClassifier(
            loss="log_loss",
            penalty="l2",
            alpha=alpha,
            max_iter=SGD_MAX_ITER,
            tol=SGD_TOL,
            random_state=rng,
            class_weight={i: float(w) for i, w in enumerate(weights)},
        )
        classifier.fit(x, y)
        coef = np.atleast_2d(classifier.coef_)
        intercept = np.atleast_1d(classifier.intercept_)
        if n_classes == 2:  # binary SGD has one row: the score of class 1
            coef = np.vstack([-coef[0], coef[0]])
            intercept = np.array([-intercept[0], intercept[0]])
        self._coef_columns = [tuple(float(v) for v in coef[:, j]) for j in range(coef.shape[1])]
        self._intercept = tuple(float(v) for v in intercept)
        return len(self._vocabulary)

    def _featurise_matrix(self, normalised_texts: list[str]) -> object:
        import scipy.sparse as sp

        rows, cols, vals = [], [], []
        for r, text in enumerate(normalised_texts):
            for j, w in self._features(text).items():
                rows.append(r)
                cols.append(j)
                vals.append(w)
        return sp.csr_matrix((vals, (rows, cols)), shape=(len(normalised_texts), len(self._idf)))

    def _features(self, normalised_text: str) -> dict[int, float]:
        """Tf-idf of the kept vocabulary, L2-normalised (sklearn's TfidfVectorizer defaults)."""
        counts = Counter(
            self._vocabulary[t]
            for t in tokenize_light(normalised_text.lower())
            if t in self._vocabulary
        )
        weights = {j: n * self._idf[j] for j, n in counts.items()}
        norm = math.sqrt(sum(w * w for w in weights.values()))
        if norm == 0.0:
            return {}
        return {j: w / norm for j, w in weights.items()}

    # -- parsing --------------------------------------------------------------------------
    def class_probabilities(self, text: str) -> dict[str | None, float]:
        """One-vs-rest sigmoid probability of every class (None = no command); not normalised."""
        scores = list(self._intercept)
        for j, w in self._features(normalize(text)).items():
            column = self._coef_columns[j]
            for k in range(len(scores)):
                scores[k] += w * column[k]
        return {name: _sigmoid(s) for name, s in zip(self._class_names, scores, strict=True)}

    def decide(self, text: str) -> tuple[str | None, float]:
        """Snips' own decision, without the threshold: (intent or None, probability)."""
        if not text:
            return None, 1.0
        intent = self._lookup.get(lookup_key(text, self.resources.stop_words))
        if intent is not None:
            return intent, 1.0
        probabilities = self.class_probabilities(text)
        # Snips sorts by probability (stable), so ties go to the lower class index.
        best = max(self._class_names, key=lambda name: probabilities[name])
        return best, probabilities[best]

    def parse(self, text: str) -> NluResult:
        """Decide the intent of ``text`` (acceptance rule applied); never raises for a string."""
        intent, probability = self.acceptance.apply(text, *self.decide(text))
        return NluResult(intent=intent, probability=probability, engine=self.engine)


def _sigmoid(score: float) -> float:
    if score >= 0:
        return 1.0 / (1.0 + math.exp(-score))
    z = math.exp(score)
    return z / (1.0 + z)
