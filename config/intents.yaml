# Voice commands of the exoskeleton: intents and example phrases in Snips NLU's dataset YAML
# format (one `type: intent` document per intent). Both NLU engines train on this file at load
# time: the built-in engine (appliance.speech.nlu.builtin) and, where it installs, the real
# snips-nlu 0.20.2. See docs/nlu.md.
#
# The first phrases of every intent are the paper's list, which followed the wake word:
#   robot {keep moving, don't change, maintain speed, stand up, stand, sit down, sit,
#          stop moving, stop, walk forward, walk, move forward, move, forward, slow down,
#          slow, speed up, go faster, faster}
# The wake word itself is NOT part of any phrase: the speech pipeline strips it first.
# Intent names are fixed by the motion controller: maintain, stand, sit, stop, walk,
# slow_down, speed_up. Phrases are plain text: Snips' slot syntax ([slot:entity](value)) is
# refused by the loader, and one phrase may not belong to two intents.
---
type: intent
name: maintain
utterances:
  # paper
  - keep moving
  - don't change
  - maintain speed
  # variants
  - keep going
  - keep walking
  - keep this speed
  - keep the same speed
  - keep the pace
  - stay at this speed
  - hold this speed
  - hold the speed
  - maintain this speed
  - maintain the pace
  - maintain
  - don't change the speed
  - don't change anything
  - no change
  - same speed
  - carry on
  - continue
  - continue walking

---
type: intent
name: stand
utterances:
  # paper
  - stand up
  - stand
  # variants
  - stand up please
  - stand up now
  - please stand up
  - get up
  - get up now
  - stand upright
  - rise
  - rise up
  - help me stand up
  - help me get up
  - time to stand up

---
type: intent
name: sit
utterances:
  # paper
  - sit down
  - sit
  # variants
  - sit down please
  - sit down now
  - please sit down
  - take a seat
  - have a seat
  - sit back down
  - be seated
  - help me sit down
  - time to sit down

---
type: intent
name: stop
utterances:
  # paper
  - stop moving
  - stop
  # variants
  - stop walking
  - stop now
  - stop here
  - stop right there
  - stop right now
  - please stop
  - halt
  - freeze
  - stop the walk
  - stop stepping

---
type: intent
name: walk
utterances:
  # paper
  - walk forward
  - walk
  - move forward
  - move
  - forward
  # variants (not "start walking" / "start moving": one vowel from the stop phrases "stop
  # walking" / "stop moving", and Whisper heard a Pico voice's "robot, stop moving" as
  # "Robot, start moving."; docs/speech.md)
  - begin walking
  - walk ahead
  - walk forwards
  - go forward
  - go forwards
  - move ahead
  - step forward
  - let's walk
  - take a walk
  - walk now

---
type: intent
name: slow_down
utterances:
  # paper
  - slow down
  - slow
  # variants
  - slower
  - go slower
  - walk slower
  - move slower
  - slow it down
  - slow down a bit
  - reduce speed
  - reduce the speed
  - decrease speed
  - decrease the speed
  - less speed
  - not so fast
  - walk more slowly

---
type: intent
name: speed_up
utterances:
  # paper
  - speed up
  - go faster
  - faster
  # variants
  - walk faster
  - move faster
  - speed it up
  - speed up a bit
  - increase speed
  - increase the speed
  - more speed
  - quicker
  - go quicker
  - walk quicker
  - hurry up
  - pick up the pace
