"""The exoskeleton's own sound at the headset while it walks, for the speech benchmarks.

Why: the commands that matter most while walking ("stop", "slow down") are said over the
sound of six geared motors, and none of the eval set's noises is like it: the fan and the
hum are steady, the babble is speech. Motor whine rises and falls with every step and sits
in the speech band. No recording of an Exo-H3 is available here, so this is a model, driven
by the gait the motion process itself plays (``appliance.motion.simulate``, the shipped
config): each joint's motor sings at a pitch proportional to its speed (harmonics of the
motor's electrical frequency and a gear-mesh tone in a band of noise), louder the faster it
turns and silent at the joint's turning points, and each heel strike thumps.

The numbers of ``MotorSound`` are assumptions, not the H3's (its gear ratio, pole pairs and
tooth count are not published in the reference notes); they are chosen so that the tones
sweep the band where speech is. Read what is measured over it as a bound for a whining,
stepping noise, not as the H3 itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.motion.config import load_motion_config
from appliance.motion.joints import TYPE_OF_JOINT
from appliance.motion.simulate import simulate
from appliance.speech.capture import SAMPLE_RATE_HZ

TICK_S = 0.01  # the motion process's 100 Hz
#: Beyond this the tones are left out: below Nyquist (8 kHz) with room, so nothing aliases.
MAX_TONE_HZ = 7500.0


@dataclass(frozen=True)
class MotorSound:
    """How a joint's speed becomes sound. Every number is an assumption (module docstring)."""

    gear_ratio: float = 100.0  # harmonic drives come in about 30:1 to 160:1
    pole_pairs: int = 4  # motor electrical frequency = pole pairs x shaft revolutions/s
    harmonics: int = 12  # of the electrical frequency, amplitude 1/k
    mesh_teeth: int = 60  # gear-mesh tone = teeth x shaft revolutions/s
    mesh_level: float = 0.7  # the mesh band against the first electrical harmonic
    reference_speed_deg_s: float = 60.0  # the joint speed at which a motor sounds at level 1
    joint_level: tuple[tuple[str, float], ...] = (("hip", 1.0), ("knee", 1.0), ("ankle", 0.6))
    heel_strike_level: float = 3.0  # a thump's peak against the motors' RMS
    heel_strike_s: float = 0.04  # its decay time

    def level_of(self, joint_type: str) -> float:
        return dict(self.joint_level)[joint_type]


@dataclass(frozen=True)
class Gait:
    """Steady walking, one row per 100 Hz tick, the joints in JOINTS order: (n, 6) each."""

    speeds_deg_s: np.ndarray
    angles_deg: np.ndarray


def steady_gait(duration_s: float, speed_ups: int = 0) -> Gait:
    """``duration_s`` of steady walking at the shipped gait, ``speed_ups`` "speed up"
    commands faster.

    The controller and plant model of ``exovoice simulate`` play stand, walk and the speed
    ups; the stretch after the gait has settled is returned, ``duration_s`` long."""
    cfg = load_motion_config(None)
    settle_s = 14.0 + 2.0 * speed_ups  # stand up (5 s), initiation, each ramp of 2 s
    script = [(0.0, "stand"), (6.0, "walk")]
    script += [(12.0 + 2.0 * k, "speed_up") for k in range(speed_ups)]
    dt = cfg.control_period_s
    start, ticks = round(settle_s / dt), round(duration_s / dt)
    run = simulate(cfg, script, (start + ticks + 2) * dt)
    if run.state[-1] != "walk":
        raise RuntimeError(f"the gait did not reach steady walking (state {run.state[-1]!r})")
    angles = run.q_meas_deg[start : start + ticks + 1]
    return Gait(np.abs(np.diff(angles, axis=0)) / dt, angles[1:])


def walking_noise(n_samples: int, gait: Gait, rng: np.random.Generator,
                  sound: MotorSound = MotorSound()) -> np.ndarray:
    """``n_samples`` of the six motors and the heel strikes, unit RMS, starting at a random
    point of ``gait``, which repeats as long as needed."""
    speeds_100hz, angles_100hz = gait.speeds_deg_s, gait.angles_deg
    ticks = len(speeds_100hz)
    offset = int(rng.integers(0, ticks))
    t_ticks = offset + np.arange(n_samples) / (SAMPLE_RATE_HZ * TICK_S)
    x = np.zeros(n_samples)
    for j, joint_type in enumerate(TYPE_OF_JOINT):
        speed = np.interp(t_ticks % ticks, np.arange(ticks), speeds_100hz[:, j], period=ticks)
        shaft_rev_s = speed / 360.0 * sound.gear_ratio
        envelope = sound.level_of(joint_type) * speed / sound.reference_speed_deg_s
        phase0 = rng.uniform(0.0, 2.0 * np.pi)
        shaft_phase = 2.0 * np.pi * np.cumsum(shaft_rev_s) / SAMPLE_RATE_HZ + phase0
        electrical_hz = sound.pole_pairs * shaft_rev_s
        for k in range(1, sound.harmonics + 1):
            audible = k * electrical_hz < MAX_TONE_HZ
            x += audible * envelope / k * np.sin(k * sound.pole_pairs * shaft_phase)
        mesh_hz = sound.mesh_teeth * shaft_rev_s
        # The mesh tone wobbles: a band of noise around it (amplitude-modulated tone).
        wobble = 1.0 + 0.5 * _lowpass_noise(n_samples, 40.0, rng)
        x += (mesh_hz < MAX_TONE_HZ) * envelope * sound.mesh_level * wobble * np.sin(
            sound.mesh_teeth * shaft_phase)
    rms = float(np.sqrt(np.mean(x**2))) + 1e-12
    x /= rms
    x += sound.heel_strike_level * _heel_strikes(t_ticks, angles_100hz, rng, sound)
    return x / (float(np.sqrt(np.mean(x**2))) + 1e-12)


def _heel_strikes(t_ticks: np.ndarray, angles_100hz: np.ndarray, rng: np.random.Generator,
                  sound: MotorSound) -> np.ndarray:
    """A decaying low thump where each knee straightens before stance: the knee angle's
    local minima (the H3's convention: flexion positive, upright 0)."""
    ticks = len(angles_100hz)
    out = np.zeros(len(t_ticks))
    n_thump = int(4 * sound.heel_strike_s * SAMPLE_RATE_HZ)
    tt = np.arange(n_thump) / SAMPLE_RATE_HZ
    for j, joint_type in enumerate(TYPE_OF_JOINT):
        if joint_type != "knee":
            continue
        knee = angles_100hz[:, j]
        minima = [i for i in range(1, ticks - 1)
                  if knee[i] <= knee[i - 1] and knee[i] < knee[i + 1]]
        for m in minima:
            # every time the repeating gait reaches this tick within the window
            first = t_ticks[0] - (t_ticks[0] % ticks) + m
            for at in np.arange(first, t_ticks[-1] + 1, ticks):
                if at < t_ticks[0]:
                    continue
                start = int(np.rint((at - t_ticks[0]) * SAMPLE_RATE_HZ * TICK_S))
                if start >= len(out):
                    break
                thump = (np.exp(-tt / sound.heel_strike_s)
                         * np.sin(2 * np.pi * rng.uniform(80.0, 160.0) * tt)
                         + 0.3 * _lowpass_noise(n_thump, 600.0, rng) * np.exp(-tt / 0.01))
                end = min(len(out), start + n_thump)
                out[start:end] += thump[: end - start]
    return out


def _lowpass_noise(n: int, cutoff_hz: float, rng: np.random.Generator) -> np.ndarray:
    """White noise low-passed at ``cutoff_hz`` (brick wall, in the FFT), unit RMS."""
    spec = np.fft.rfft(rng.standard_normal(n))
    spec[np.fft.rfftfreq(n, 1.0 / SAMPLE_RATE_HZ) > cutoff_hz] = 0.0
    y = np.fft.irfft(spec, n)
    return y / (float(np.sqrt(np.mean(y**2))) + 1e-12)
