"""Inputs shared by the NLU tests: near misses, nonsense and the parity set."""

from __future__ import annotations

import random

NEAR_MISSES: tuple[str, ...] = (
    "hello",
    "hello there",
    "slow and steady",
    "stand by me",
    "slow and steady wins the race",
    "the bus stop",
    "what time is it",
    "how are you today",
    "nice weather today",
    "the cat sat on the mat",
    "thank you very much",
    "good morning",
    "turn the music down",
    "stand up comedy",
    "the speed of light",
    "sit com on television",
    "walk the dog tomorrow",
)

# Near misses made only of command words, which no bag-of-words engine can tell apart from a
# command; kept out of the asserted list, counted in the benchmark's false-activation rate.
HARD_NEAR_MISSES: tuple[str, ...] = ("i can't stand it", "don't stop", "stop and go", "walk it off")

NONSENSE: tuple[str, ...] = ("", " ", "...", "zzz", "blorp fnord", "12345", "ok", "please")

# Words for random strings: command words mixed with everyday words, so that the random set
# hits the lookup, the classifier's features and unknown words alike.
_WORDS = [
    "stop",
    "sit",
    "stand",
    "walk",
    "move",
    "forward",
    "slow",
    "speed",
    "up",
    "down",
    "faster",
    "slower",
    "go",
    "keep",
    "maintain",
    "change",
    "don't",
    "please",
    "now",
    "the",
    "a",
    "robot",
    "hello",
    "by",
    "me",
    "and",
    "steady",
    "dog",
    "bus",
    "light",
    "music",
    "very",
    "time",
    "what",
    "is",
    "it",
    "you",
    "can",
    "i",
    "want",
    "to",
    "bit",
    "more",
    "less",
    "pace",
    "quicker",
    "halt",
    "seat",
    "take",
    "get",
    "rise",
]


def random_word_strings(count: int, seed: int = 1234) -> list[str]:
    rng = random.Random(seed)
    return [" ".join(rng.choice(_WORDS) for _ in range(rng.randint(1, 5))) for _ in range(count)]


VARIANTS: tuple[str, ...] = (
    "please stop now",
    "stop walking please",
    "could you stop",
    "sit down now please",
    "please sit",
    "stand up now",
    "get up please",
    "start walking now",
    "walk forward please",
    "go forward now",
    "please slow down",
    "slow down please",
    "go slower please",
    "speed up please",
    "walk faster please",
    "faster please",
    "keep moving please",
    "maintain this speed please",
    "don't change speed",
    "keep going now",
    "walk a bit faster",
    "walk a bit slower",
    "i want to sit down",
    "i want to stand up",
    "can you walk",
    "can you stop",
    "just stop",
    "okay stop",
    "hey walk",
    "let's go faster",
)
