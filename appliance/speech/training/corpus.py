"""What the training voices say: every command phrase of the intents file with the wake
word, the same phrases without it, the wake word alone, and two kinds of non-commands:
everyday sentences without the wake word and the wake word followed by an everyday sentence.

The everyday sentences are written for training and share no sentence with the evaluation
set's distractors (``appliance.speech.evaluation.evalset.DISTRACTORS``; a test checks it), so the
evaluation's false-activation figures are on sentences the model never heard. Several of them
hold command words in a non-command sense ("I can't stand the cold"): the hardest negatives.
"""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from appliance.speech.command_model import NONE, WAKE_ONLY, WAKE_OTHER

WAKE_PREFIXES = ("{w} ", "{w}, ", "okay {w}, ", "hey {w}, ", "{w}, please ", "{w}... ")
COMMAND_SUFFIXES = ("", "", "", "", " please", " now")
WAKE_ALONE = ("{w}", "{w}.", "hey {w}", "okay {w}", "{w}?")

EVERYDAY = (
    "is it going to rain later", "where did I leave my glasses", "call my daughter",
    "I would like a cup of tea", "turn on the lights", "play some music",
    "what day is it today", "how far is the kitchen", "tell me a joke",
    "the doctor said I am doing well", "my knee feels a bit stiff", "open the window",
    "I had eggs for breakfast", "remind me to take my pills", "is anyone at the door",
    "the physio comes on tuesday", "can you hear me", "thank you very much",
    "good morning everyone", "that was a long day", "let's try again tomorrow",
    "I like the blue one better", "the bus was late again", "what is the weather like",
    "set an alarm for seven", "my phone is in the other room", "say something funny",
    "I can't stand the cold", "we should walk the dog later", "it's a nice place to sit",
    "I stopped by the shop", "the speed limit here is thirty", "slowly but surely",
    "faster than I thought", "she stood up for herself", "he sat next to me",
    "the walk to the park is short", "don't stop me now, said the song", "stand by for news",
    "this chair is very comfortable", "the lift is out of order", "how are things at home",
    "I need to see the nurse", "the garden looks lovely", "can we go outside",
    "what's for lunch", "where is the bathroom", "who is coming to visit",
    "my battery is low", "the floor is slippery here", "mind the step",
    "I'm feeling a little tired", "let me think about it", "not right now",
    "maybe later", "what was that noise", "I forgot my keys", "it's too warm in here",
    "switch off the television", "read me the news", "how do you spell that",
    "my sister lives in town", "that's a good idea", "I don't know", "see you later",
    "I'm going to the hospital", "the food was cold", "we need more milk",
    "turn the volume up", "what's your name", "are you listening", "never mind",
)
NEAR_COMMAND_NO_WAKE = ("I will {p} later", "don't {p} yet", "{p}, {w}", "can you {p}",
                        "they told me to {p}", "{p}, {w}, {p}")


@dataclass(frozen=True)
class Utterance:
    text: str
    label: str


def command_phrases(intents: Mapping[str, Sequence[str]]) -> dict[str, list[str]]:
    return {name: [p.strip() for p in phrases if p.strip()] for name, phrases in
            intents.items()}


def sample_utterances(intents: Mapping[str, Sequence[str]], wake_word: str,
                      rng: random.Random, *, n_wake_per_intent: int, n_bare_per_intent: int,
                      n_wake_only: int, n_wake_other: int, n_none: int) -> list[Utterance]:
    """One voice's share of the corpus, drawn at random (the seed decides)."""
    w = wake_word
    out: list[Utterance] = []
    phrases = command_phrases(intents)
    for intent, ps in sorted(phrases.items()):
        for _ in range(n_wake_per_intent):
            text = (rng.choice(WAKE_PREFIXES).format(w=w) + rng.choice(ps)
                    + rng.choice(COMMAND_SUFFIXES))
            out.append(Utterance(text, f"wake:{intent}"))
        for _ in range(n_bare_per_intent):
            out.append(Utterance(rng.choice(ps) + rng.choice(COMMAND_SUFFIXES),
                                 f"bare:{intent}"))
    for _ in range(n_wake_only):
        out.append(Utterance(rng.choice(WAKE_ALONE).format(w=w), WAKE_ONLY))
    for _ in range(n_wake_other):
        out.append(Utterance(rng.choice(WAKE_PREFIXES[:4]).format(w=w)
                             + rng.choice(EVERYDAY), WAKE_OTHER))
    all_phrases = [p for ps in phrases.values() for p in ps]
    for i in range(n_none):
        if i % 3 == 2:
            # Command words without the wake word before them, or with it after them.
            text = rng.choice(NEAR_COMMAND_NO_WAKE).format(p=rng.choice(all_phrases), w=w)
        else:
            text = rng.choice(EVERYDAY)
        out.append(Utterance(text, NONE))
    return out
