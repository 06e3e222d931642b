"""PocketSphinx engine: the PyPI wheel's en-us acoustic model and dictionary with a JSGF
grammar generated from the intents. Needs no download, so it is the default on a fresh machine.

The grammar decoder will happily insert the wake word into speech that lacks it ("sit down"
came out as "robot sit down", word posterior 1.0), so the wake word is verified by a second
decoder running alongside: PocketSphinx keyword spotting, which scores the wake word against
a phone loop (a likelihood ratio, unlike the grammar's posteriors). On the tuning voices a
threshold of 1e-20 kept 47 of 52 wake words and accepted none of 24 commands said without it.

Beams are far narrower than PocketSphinx's large-vocabulary defaults: with a grammar of a few
dozen words the wide defaults only cost CPU (RTF 0.8 measured), not accuracy.
"""

from __future__ import annotations

import logging
import os
import re
import tempfile

import numpy as np

from appliance.speech.grammar import CommandVocabulary, jsgf_grammar
from appliance.speech.recognizer import PocketsphinxSettings, Transcript, Word

log = logging.getLogger(__name__)
FRAME_RATE_HZ = 100  # PocketSphinx feature frames per second
SAMPLE_RATE_HZ = 16000
MIN_RETRY_TAIL_S = 0.05  # less known pause than this: no second pass
_ALT_PRON = re.compile(r"\(\d+\)$")


def dictionary_entries(path: str, words: set[str]) -> list[tuple[str, str]]:
    """(word, pronunciation) lines of a CMUdict-format file for ``words``, alternates too."""
    out = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            head, _, pron = line.strip().partition(" ")
            if _ALT_PRON.sub("", head) in words and pron:
                out.append((head, pron.strip()))
    return out


class PocketsphinxRecognizer:
    engine = "pocketsphinx"

    def __init__(self, vocab: CommandVocabulary, settings: PocketsphinxSettings) -> None:
        import pocketsphinx

        model = pocketsphinx.get_model_path()
        entries = dictionary_entries(os.path.join(model, "en-us", "cmudict-en-us.dict"),
                                     vocab.words)
        restricted = vocab.restrict({_ALT_PRON.sub("", w) for w, _ in entries})
        # A dictionary of just these words: the full CMUdict costs each decoder ~10 MB.
        self._dict_dir = tempfile.TemporaryDirectory(prefix="exovoice-dict-")
        dict_path = os.path.join(self._dict_dir.name, "commands.dict")
        with open(dict_path, "w", encoding="utf-8") as fh:
            fh.writelines(f"{w} {pron}\n" for w, pron in entries)
        config = pocketsphinx.Config(
            hmm=os.path.join(model, "en-us", "en-us"), dict=dict_path,
            lm=None, loglevel="FATAL", beam=settings.beam, pbeam=settings.beam,
            wbeam=settings.word_beam, fillprob=settings.filler_prob,
        )
        self._decoder = pocketsphinx.Decoder(config)
        dropped = set(vocab.phrases) - set(restricted.phrases)
        if dropped:
            log.warning("phrases not in the PocketSphinx dictionary, not recognisable: %s",
                        ", ".join(sorted(dropped)))
        self.vocab = restricted
        self.grammar = jsgf_grammar(restricted, settings.garbage_weight)
        self._decoder.add_jsgf_string("commands", self.grammar)
        self._decoder.activate_search("commands")
        self._spotter = None
        if settings.wake_threshold > 0:
            self._spotter = pocketsphinx.Decoder(pocketsphinx.Config(
                hmm=os.path.join(model, "en-us", "en-us"),
                dict=dict_path, lm=None, loglevel="FATAL", keyphrase=restricted.wake_word,
                kws_threshold=settings.wake_threshold,
            ))
        self._in_utt = False
        self._initial_cmn = self._decoder.get_cmn()
        self._retry_tail_s = settings.retry_tail_s
        self._utt_audio: list[bytes] = []
        self._utt_cmn = self._initial_cmn
        self.retries = 0  # utterances decoded a second time (see _redecode_with_tail)

    def reset(self) -> None:
        """Forget everything earlier audio taught the front end (channel estimate, noise
        statistics, feature buffers), so that unrelated files are decoded independently of
        their order. ``set_cmn`` and ``start_stream`` alone were not enough: the same file
        run twice in a row decoded alternately as "robot stop" and "robot"; only rebuilding
        the feature extraction (``reinit_feat``, 0.1 ms) made repeats identical.
        """
        if self._in_utt:
            self._decoder.end_utt()
            if self._spotter is not None:
                self._spotter.end_utt()
            self._in_utt = False
        for decoder in (self._decoder, self._spotter):
            if decoder is not None:
                decoder.reinit_feat()
                decoder.set_cmn(self._initial_cmn)

    def start(self) -> None:
        if self._in_utt:
            self._decoder.end_utt()
        self._utt_audio = []
        self._utt_cmn = self._decoder.get_cmn()
        self._decoder.start_utt()
        if self._spotter is not None:
            self._spotter.start_utt()
        self._in_utt = True

    def feed(self, frame: np.ndarray) -> None:
        raw = np.ascontiguousarray(frame, dtype="<i2").tobytes()
        if self._retry_tail_s > 0:
            self._utt_audio.append(raw)
        self._decoder.process_raw(raw, False, False)
        if self._spotter is not None:
            self._spotter.process_raw(raw, False, False)

    def partial(self) -> list[str]:
        hyp = self._decoder.hyp()
        return hyp.hypstr.split() if hyp is not None and hyp.hypstr else []

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        first_pass_words = self.partial()  # the search's best path so far (a second pass may
        self._decoder.end_utt()            # only confirm it, see _redecode_with_tail)
        self._in_utt = False
        detections: list[tuple[int, int]] | None = None  # None: no spotter, trust the grammar
        if self._spotter is not None:
            self._spotter.end_utt()
            detections = ([(seg.start_frame, seg.end_frame) for seg in self._spotter.seg()]
                          if self._spotter.hyp() is not None else [])
        tail_s = min(self._retry_tail_s, trailing_pause_s)
        if self._decoder.hyp() is None and tail_s >= MIN_RETRY_TAIL_S:
            confirmed = self._redecode_with_tail(tail_s, first_pass_words)
        else:
            confirmed = True
        self._utt_audio = []
        if self._decoder.hyp() is None or not confirmed:
            return Transcript(())
        wake = set(self.vocab.wake_word.split())
        words = []
        for seg in self._decoder.seg():
            text = _ALT_PRON.sub("", seg.word)
            if text.startswith(("<", "[", "+")):
                continue  # silence and noise fillers
            confidence = float(min(max(seg.prob, 0.0), 1.0))
            if text in wake and detections is not None and not any(
                    spans_agree((seg.start_frame, seg.end_frame), d) for d in detections):
                confidence = 0.0  # the spotter did not hear it there: the gate refuses
            words.append(Word(text, confidence,
                              seg.start_frame / FRAME_RATE_HZ, seg.end_frame / FRAME_RATE_HZ))
        return Transcript(tuple(words))

    def _redecode_with_tail(self, tail_s: float, first_pass_words: list[str]) -> bool:
        """A second pass when the grammar search ended outside a final state.

        PocketSphinx's grammar search returns no result at all ("final result does not
        match the grammar") when, at the last frame, no path has left the last word of a
        command: the utterance ended while the search was still inside that word. That is a
        knife edge: the shipped "robot sit down" recording, denoised, decoded with soxr's
        SIMD resampler and gave nothing with its scalar one (``SOXR_USE_SIMD=0``, as on a
        CPU without AVX-512), a difference in the last bits of the samples. So the utterance
        is decoded again from the channel estimate it started with, with ``tail_s`` of its
        own trailing pause appended, giving the search the frames it needs to leave the word.
        Only utterances that ended in a measured pause qualify (the caller passes how much
        of the end is pause): repeating the end of an utterance cut mid-word would make the
        decoder hear speech twice and invent words. Only this failure pays for it (one more
        decode); the wake word spotter's first-pass result stands, and every word still needs
        its posterior and the spotter's agreement.

        Returns True only if the second pass heard exactly the words the first pass's best
        path already held (it let the search leave the last word, nothing more). A second
        pass that adds or changes words is refused: "hello, how are you" (no wake word) had
        the partial "robot now reduce" and, given the pause, became "robot now reduce speed",
        a false activation on the held-out voices.
        """
        if not self._utt_audio:
            return False
        audio = b"".join(self._utt_audio)
        tail = audio[-2 * int(tail_s * SAMPLE_RATE_HZ):]
        self.retries += 1
        self._decoder.set_cmn(self._utt_cmn)
        self._decoder.start_utt()
        self._decoder.process_raw(audio + tail, False, True)
        self._decoder.end_utt()
        words = self.partial()  # after end_utt: the second pass's final words
        confirmed = bool(words) and words == first_pass_words
        log.info("grammar search ended outside a final state; second pass with %.2f s of "
                 "the trailing pause: %s%s", tail_s,
                 repr(" ".join(words)) if words else "no result",
                 "" if confirmed or not words else
                 f" (refused: the first pass had {' '.join(first_pass_words)!r})")
        return confirmed


def spans_agree(a: tuple[int, int], b: tuple[int, int], min_overlap: float = 0.5) -> bool:
    """True if two (start, end) frame spans share at least ``min_overlap`` of the shorter.

    The grammar decoder must place the wake word somewhere in every command, so it puts
    "robot" on whatever sound fits best ("let me sit here for a while" -> "robot okay be
    seated"); the spotter may fire on a different stretch of the same utterance ("for a
    while"). Only when both decoders hear the wake word in the same place is it verified.
    """
    overlap = min(a[1], b[1]) - max(a[0], b[0]) + 1
    shorter = min(a[1] - a[0], b[1] - b[0]) + 1
    return shorter > 0 and overlap >= min_overlap * shorter
