"""Recognition vocabularies generated from the intents file, so that there is one list of
command phrases (``config/intents.yaml``) and the decoders can never drift from the NLU.

The grammar gives out-of-vocabulary speech a way out, because a decoder that can only output
commands turns "hello" into "slow": utterances are either ``[garbage] WAKE [filler]* COMMAND
[filler]*`` or garbage alone. The garbage branch is a loop over short, common English words
that cover a broad range of sounds; its weight is a prior that trades false rejections against
false activations.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

FILLER_WORDS: tuple[str, ...] = ("please", "okay", "now")

# Short, frequent words of varied phonetic shape. None of them is part of a command or filler.
# Kept short on purpose: every garbage word is another branch the decoder searches at every
# frame (a 39-word loop measured RTF 3 on this machine; this one stays near the grammar's cost).
GARBAGE_WORDS: tuple[str, ...] = (
    "the", "a", "oh", "hi", "hello", "what", "how", "are", "you", "me", "by", "is", "it",
)

_WORD_RE = re.compile(r"[a-z]+(?:'[a-z]+)?")


def normalize_words(text: str) -> list[str]:
    """Lower-case words without punctuation ("Robot, STOP!" -> ["robot", "stop"])."""
    return _WORD_RE.findall(text.lower())


@dataclass(frozen=True)
class CommandVocabulary:
    """Everything the decoders need: wake word, command phrases, fillers, garbage words."""

    wake_word: str
    phrases: tuple[str, ...]  # normalized command phrases, longest first
    fillers: tuple[str, ...] = FILLER_WORDS
    garbage: tuple[str, ...] = GARBAGE_WORDS
    # The first phrase of each intent, in the file's order (the paper's list): what a
    # free-text recogniser is prompted with (engine_whisper).
    prompt_phrases: tuple[str, ...] = ()
    # The stop intent's one-word phrases ("stop", "halt", "freeze"): each alone means stop,
    # so a free-text recogniser can read them among other words (engine_whisper).
    stop_words: tuple[str, ...] = ()
    # (phrase, intent) for every phrase: what a phrase means, for matching by sound
    # (engine_whisper, phonetic_match); the NLU still decides what an utterance means.
    intent_of: tuple[tuple[str, str], ...] = ()

    @classmethod
    def from_intents(
        cls, intents: Mapping[str, Iterable[str]], wake_word: str,
        fillers: tuple[str, ...] = FILLER_WORDS, garbage: tuple[str, ...] = GARBAGE_WORDS,
        max_words: int = 0, stop_intent: str = "stop",
    ) -> CommandVocabulary:
        """``max_words`` > 0 keeps only phrases that short for the decoder (the NLU still
        knows all of them): fewer, more distinct alternatives cost less and confuse less."""
        wake = " ".join(normalize_words(wake_word))
        if not wake:
            raise ValueError("wake word is empty")
        phrases: set[str] = set()
        intent_of: dict[str, str] = {}
        firsts: list[str] = []
        stop_words: list[str] = []
        for name, examples in intents.items():
            first = True
            for example in examples:
                words = [w for w in normalize_words(example) if w not in fillers]
                # The wake word is the gate, not part of a command.
                while words[: len(wake.split())] == wake.split():
                    words = words[len(wake.split()) :]
                if words and (max_words <= 0 or len(words) <= max_words):
                    phrases.add(" ".join(words))
                    intent_of.setdefault(" ".join(words), name)
                if first and words and " ".join(words) not in firsts:
                    firsts.append(" ".join(words))
                if name == stop_intent and len(words) == 1 and words[0] not in stop_words:
                    stop_words.append(words[0])
                first = False
        if not phrases:
            raise ValueError("the intents file has no command phrases")
        command_words = {w for p in phrases for w in p.split()} | set(wake.split())
        garbage_clean = tuple(w for w in garbage if w not in command_words and w not in fillers)
        ordered = tuple(sorted(phrases, key=lambda p: (-len(p.split()), p)))
        return cls(wake, ordered, fillers, garbage_clean, tuple(firsts), tuple(stop_words),
                   tuple(sorted(intent_of.items())))

    @property
    def words(self) -> set[str]:
        return ({w for p in self.phrases for w in p.split()} | set(self.wake_word.split())
                | set(self.fillers) | set(self.garbage))

    def naming_words(self) -> dict[str, str]:
        """Words that name one intent and no other: a phrase by themselves ("sit", "slow")
        or the first word of two of its phrases ("keep", "don't"). A text that has one says
        which command it is about, so a reading by sound that gives another intent
        contradicts it (engine_whisper). Words two intents share ("up", "down", "go",
        "walking") and the rest of a phrase ("this", "right") name nothing."""
        uses: dict[str, set[str]] = {}
        firsts: dict[tuple[str, str], int] = {}
        for phrase, intent in self.intent_of:
            words = phrase.split()
            for w in words:
                uses.setdefault(w, set()).add(intent)
            firsts[(words[0], intent)] = firsts.get((words[0], intent), 0) + 1
        alone = {p for p, _ in self.intent_of if " " not in p}
        naming: dict[str, str] = {}
        for w, intents in uses.items():
            if len(intents) == 1:
                (intent,) = intents
                if w in alone or firsts.get((w, intent), 0) >= 2:
                    naming[w] = intent
        return naming

    def command_heads(self) -> frozenset[str]:
        """The first words of a phrase that are no phrase themselves ("keep" of "keep
        moving", "speed" of "speed up"): where a wearer who speaks slowly may pause inside a
        command (engine_whisper joins the halves)."""
        return frozenset(" ".join(p.split()[:k]) for p in self.phrases
                         for k in range(1, len(p.split()))) - set(self.phrases)

    def restrict(self, known: Iterable[str]) -> CommandVocabulary:
        """Drop phrases with words a decoder's dictionary lacks (they could never be heard)."""
        ok = set(known)
        missing = [w for w in self.wake_word.split() if w not in ok]
        if missing:
            raise ValueError(f"wake word {self.wake_word!r} has unknown words: {missing}")
        phrases = tuple(p for p in self.phrases if all(w in ok for w in p.split()))
        if not phrases:
            raise ValueError("no command phrase is in the recogniser's dictionary")
        return CommandVocabulary(
            self.wake_word, phrases, tuple(w for w in self.fillers if w in ok),
            tuple(w for w in self.garbage if w in ok),
        )

    def is_complete_command(self, words: list[str]) -> bool:
        """True if ``words`` is WAKE [fillers] PHRASE [fillers], i.e. nothing more is needed."""
        core = [w for w in words if w not in self.fillers]
        wake = self.wake_word.split()
        if wake[0] not in core:
            return False
        start = core.index(wake[0])
        if core[start : start + len(wake)] != wake:
            return False
        return " ".join(core[start + len(wake) :]) in self.phrases


def _jsgf_token(word: str) -> str:
    return word


def jsgf_grammar(vocab: CommandVocabulary, garbage_weight: float) -> str:
    """A JSGF grammar for PocketSphinx: a command utterance, or garbage alone."""
    commands = " | ".join(" ".join(_jsgf_token(w) for w in p.split()) for p in vocab.phrases)
    fillers = " | ".join(vocab.fillers) if vocab.fillers else "<VOID>"
    lines = [
        "#JSGF V1.0;",
        "grammar exovoice;",
    ]
    # The wake word is mandatory in a command: made optional, the decoder dropped it from 8
    # of 36 clean commands. That makes the decoder insert it into commands said without it
    # ("walk forward" -> "robot walk forward"), which the wake word spotter of the
    # PocketSphinx engine then vetoes.
    command = f"[<filler>] {vocab.wake_word} [<filler>] <command> [<filler>] [<filler>]"
    wake_only = f"{vocab.wake_word} [<filler>]"
    if vocab.garbage and garbage_weight > 0:
        lines += [
            f"public <utterance> = /1/ <command_utterance> | /1/ {wake_only} "
            f"| /{garbage_weight:.6g}/ <garbage>;",
            f"<command_utterance> = {command};",
            # One word, no loop: a loop over garbage words costs RTF ~1 and inserts words
            # everywhere; the decoder's [SPEECH]/[NOISE] fillers absorb the rest.
            f"<garbage> = {' | '.join(vocab.garbage)};",
        ]
    else:
        lines.append(f"public <utterance> = {command} | {wake_only};")
    lines += [f"<filler> = {fillers};", f"<command> = {commands};"]
    return "\n".join(lines) + "\n"


def vosk_grammar(vocab: CommandVocabulary) -> list[str]:
    """A Vosk grammar: phrases the decoder may chain, plus "[unk]" for everything else."""
    items = [vocab.wake_word, *vocab.fillers, *vocab.phrases]
    return [*dict.fromkeys(items), "[unk]"]
