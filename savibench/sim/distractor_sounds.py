"""The 102 periodic distractor sounds of the default bank: 34 families of everyday repeating sounds
(phone rings, sirens, fans, clocks ...), three variants each.

SoundSpaces' distractors are 102 periodic sounds disjoint from the object sounds; these stand in for
them. A variant draws its key parameter (pitch, rate, tempo) from its own third of the family's
range, so ``phone_ring_1`` and ``phone_ring_3`` are clearly different sounds of the same kind.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import signal

from savibench.sim.sound_synthesis import (
    SAMPLE_RATE,
    Rng,
    envelope,
    filtered,
    glide_phase,
    harmonic_tone,
    mix,
    noise_burst,
    place,
    ringing,
    samples,
    shaped_noise,
    silence,
    stick_slip,
    struck,
    times,
    unit,
)

VARIANTS = 3
METAL = (1.0, 2.32, 3.87, 5.41)
WOOD = (1.0, 1.58, 2.72)
BELL = (0.5, 1.0, 1.19, 1.5, 2.0, 2.5, 3.0)


def _pick(rng: Rng, low: float, high: float, variant: int) -> float:
    """A value from the variant's own third of [low, high], so the variants of a family differ."""
    width = (high - low) / VARIANTS
    return float(low + width * (variant + rng.uniform(0.1, 0.9)))


def _repeat(cycle: np.ndarray, seconds: float) -> np.ndarray:
    """``cycle`` repeated end to end to fill ``seconds``."""
    return np.tile(cycle, int(np.ceil(samples(seconds) / cycle.size)))[: samples(seconds)]


def _tone(freq: float, seconds: float, harmonics: int = 1) -> np.ndarray:
    """A steady tone (odd harmonics for a buzzy, square-ish timbre) with click-free edges."""
    k = np.arange(1, 2 * harmonics, 2)
    return ringing(freq * k, 1e9, 1.0 / k, seconds) * envelope(seconds, 0.005, 0.01)


def _then(*parts: np.ndarray) -> np.ndarray:
    return np.concatenate(parts)


def _tick(rng: Rng, freq: float, ratios: tuple[float, ...]) -> np.ndarray:
    """A small hard click: a tiny struck body plus its contact transient."""
    return mix(struck(rng, freq, ratios, 0.005, 0.03), noise_burst(rng, 0.01, 2000, None, 0.0002, 0.002))


def beep(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A short electronic beep repeated at a steady rate."""
    on, period = rng.uniform(0.08, 0.3), rng.uniform(0.5, 1.5)
    return _repeat(_then(_tone(_pick(rng, 600, 2600, v), on), silence(period - on)), seconds)


def phone_ring(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A telephone: two close tones warbling for a ring, then a pause."""
    low = _pick(rng, 350, 500, v)
    ring_s = rng.uniform(1.0, 2.0)
    warble = 0.5 + 0.5 * np.sign(np.sin(2 * np.pi * rng.uniform(15, 25) * times(ring_s)))
    ring = (_tone(low, ring_s) + _tone(low + rng.uniform(30, 60), ring_s)) * warble
    return _repeat(_then(ring, silence(rng.uniform(2, 4))), seconds)


def alarm_clock(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A mechanical alarm clock: a bell struck rapidly by its hammer, in bursts."""
    bell_hz, ring_s = _pick(rng, 1500, 4000, v), rng.uniform(0.6, 1.2)
    ring = silence(ring_s)
    for at in np.arange(0, ring_s, 1 / rng.uniform(12, 25)):
        place(ring, struck(rng, bell_hz, METAL, 0.05, 0.15), at)
    return _repeat(_then(ring, silence(rng.uniform(0.3, 1.0))), seconds)


def _siren(rng: Rng, low: float, period: float, seconds: float) -> np.ndarray:
    high = low * rng.uniform(1.6, 2.2)
    sweep = low + (high - low) * (0.5 - 0.5 * np.cos(2 * np.pi * times(seconds) / period))
    phase = 2 * np.pi * np.cumsum(sweep) / SAMPLE_RATE
    return sum(np.sin(k * phase) / k for k in (1, 3, 5))


def siren_wail(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """An emergency siren sweeping slowly up and down."""
    return _siren(rng, _pick(rng, 500, 900, v), rng.uniform(2, 5), seconds)


def siren_yelp(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """An emergency siren sweeping quickly (yelp)."""
    return _siren(rng, _pick(rng, 500, 900, v), rng.uniform(0.2, 0.5), seconds)


def car_horn(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A two-note car horn, honked again and again."""
    note, on = _pick(rng, 300, 520, v), rng.uniform(0.3, 1.2)
    blare = filtered(sum(2 * ((glide_phase(f, f, on) / (2 * np.pi)) % 1) - 1 for f in (note, 1.26 * note)), None, 3000)
    return _repeat(_then(blare * envelope(on, 0.02, 0.05), silence(rng.uniform(0.5, 2))), seconds)


def music_loop(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A short arpeggiated melody on a loop."""
    root, step = _pick(rng, 150, 450, v), 60 / rng.uniform(90, 150) / 2
    chord = root * 2 ** (np.array(rng.choice([(0, 4, 7, 12), (0, 3, 7, 10), (0, 5, 9, 12)])) / 12)
    loop = silence(8 * step)
    for i, note in enumerate(rng.choice(chord, 8)):
        place(loop, harmonic_tone(note, 2 * step, 4, step), i * step, 0.5 if i % 2 else 1.0)
    return _repeat(loop, seconds)


def engine(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """An idling engine: cylinder firings through the exhaust, revving gently."""
    rate = _pick(rng, 20, 60, v)
    firing = stick_slip(rng, seconds, (rate, rate), 0.02, rng.uniform(120, 300), ring=0.01)
    rev = 1 + 0.3 * np.sin(2 * np.pi * times(seconds) / rng.uniform(2, 4))
    return filtered(firing, None, 1200) * rev


def fan(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """An electric fan: blade-pass hum over rushing air, wobbling at the rotation rate."""
    blade = _pick(rng, 60, 240, v)
    hum = unit(ringing(blade * np.arange(1, 4), 1e9, (1, 0.4, 0.2), seconds))
    air = unit(shaped_noise(rng, seconds, rng.uniform(500, 1200), 2.0))
    return (0.3 * hum + air) * (1 + 0.2 * np.sin(2 * np.pi * blade / 3 * times(seconds)))


def creaking_door(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A door creaking open, over and over."""
    pitch, creak_s = _pick(rng, 150, 450, v), rng.uniform(1.5, 3)
    creak = stick_slip(rng, creak_s, (pitch, pitch * rng.uniform(1.5, 2)), 0.05, rng.uniform(600, 1500))
    return _repeat(_then(unit(creak), silence(rng.uniform(0.5, 1.5))), seconds)


def clock_tick(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A clock's tick-tock."""
    tick_hz, beat = _pick(rng, 2000, 5000, v), rng.choice([0.5, 1.0])
    tick, tock = _tick(rng, tick_hz, METAL), _tick(rng, 0.8 * tick_hz, METAL)
    gap = silence(beat - tick.size / SAMPLE_RATE)
    return _repeat(_then(tick, gap, tock, gap), seconds)


def dog_bark(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A dog barking in short runs."""
    pitch, cycle = _pick(rng, 250, 700, v), silence(rng.uniform(1.5, 3))
    for k in range(rng.integers(1, 4)):
        bark_s = rng.uniform(0.12, 0.25)
        growl = 2 * ((glide_phase(pitch, 0.7 * pitch, bark_s) / (2 * np.pi)) % 1) - 1
        bark = filtered(growl, 400, 2500) + 0.3 * filtered(rng.standard_normal(growl.size), 500, 4000)
        place(cycle, bark * envelope(bark_s, 0.01, 0.08), 0.1 + 0.35 * k)
    return _repeat(cycle, seconds)


def knocking(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """Knocks on a wooden door in groups."""
    door_hz, cycle = _pick(rng, 120, 400, v), silence(rng.uniform(2, 3))
    for k in range(rng.integers(3, 5)):
        place(cycle, struck(rng, door_hz, WOOD, 0.05, 0.3), k * rng.uniform(0.15, 0.25))
    return _repeat(cycle, seconds)


def microwave(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A microwave oven: mains hum and fan, then three beeps."""
    mains = (50, 60, 50)[v]
    cycle_s = rng.uniform(5, 8)
    hum = unit(ringing(2 * mains * np.arange(1, 5), 1e9, 1 / np.arange(1, 5), cycle_s))
    cycle = 0.5 * hum + 0.5 * unit(shaped_noise(rng, cycle_s, _pick(rng, 600, 2400, v), 1.5))
    beep_hz = rng.uniform(1500, 3000)
    for k in range(3):
        place(cycle, 3 * _tone(beep_hz, 0.15), cycle_s - 1.2 + 0.35 * k)
    return _repeat(cycle, seconds)


def kettle_whistle(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A kettle whistle swelling to a warbling tone."""
    pitch, on = _pick(rng, 1500, 3500, v), rng.uniform(2, 4)
    vibrato = pitch * (1 + 0.02 * np.sin(2 * np.pi * rng.uniform(5, 7) * times(on)))
    whistle = np.sin(2 * np.pi * np.cumsum(vibrato) / SAMPLE_RATE) + 0.3 * unit(shaped_noise(rng, on, pitch, 0.3))
    return _repeat(_then(whistle * envelope(on, 0.7 * on, 0.1), silence(rng.uniform(0.5, 1.5))), seconds)


def smoke_alarm(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A smoke alarm's three-pulse pattern."""
    pulse = _tone(_pick(rng, 2800, 3600, v), 0.5, harmonics=3)
    return _repeat(_then(pulse, silence(0.5), pulse, silence(0.5), pulse, silence(1.5)), seconds)


def doorbell(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A two-tone ding-dong doorbell."""
    ding, decay = _pick(rng, 500, 900, v), rng.uniform(0.8, 1.2)
    chime = _then(harmonic_tone(ding, 0.6, 3, decay)[: samples(0.5)], harmonic_tone(0.8 * ding, 2 * decay, 3, decay))
    return _repeat(_then(chime, silence(rng.uniform(1, 2))), seconds)


def bird_chirp(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A bird's phrase of quick chirps."""
    pitch, phrase = _pick(rng, 2500, 5500, v), silence(rng.uniform(1.5, 3))
    for k in range(rng.integers(3, 7)):
        chirp_s = rng.uniform(0.05, 0.12)
        chirp = np.sin(glide_phase(pitch, pitch * rng.uniform(0.6, 1.8), chirp_s)) * envelope(chirp_s, 0.01, 0.02)
        place(phrase, chirp, 0.15 * k)
    return _repeat(phrase, seconds)


def dripping_tap(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A tap dripping at a steady rate."""
    size, drop_s = _pick(rng, 700, 2000, v), 0.04
    drip = silence(rng.uniform(0.4, 1.2))
    place(drip, np.sin(glide_phase(size, 1.8 * size, drop_s)) * np.exp(-times(drop_s) / 0.01), 0)
    return _repeat(drip, seconds)


def metronome(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A metronome ticking, accent on the first beat of four."""
    beat, click_hz = 60 / _pick(rng, 60, 180, v), rng.uniform(1500, 2500)
    bar = silence(4 * beat)
    for k in range(4):
        place(bar, struck(rng, click_hz * (1.3 if k == 0 else 1.0), WOOD, 0.01, 0.05), k * beat)
    return _repeat(bar, seconds)


def heart_monitor(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A patient monitor beeping with each heartbeat."""
    on = rng.uniform(0.08, 0.12)
    return _repeat(_then(_tone(_pick(rng, 800, 1400, v), on), silence(60 / rng.uniform(60, 100) - on)), seconds)


def vacuum_cleaner(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A vacuum cleaner: roaring air and motor whine, pushed back and forth."""
    roar = unit(shaped_noise(rng, seconds, _pick(rng, 1500, 4500, v), 2.0))
    whine = unit(ringing(rng.uniform(250, 450) * np.arange(1, 4), 1e9, (1, 0.5, 0.3), seconds))
    return (roar + 0.3 * whine) * (1 + 0.3 * np.sin(2 * np.pi * times(seconds) / rng.uniform(1, 2)))


def washing_machine(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A washing machine drum turning: sloshing water and a thump per turn."""
    turn = _pick(rng, 0.7, 1.6, v)
    drum = unit(shaped_noise(rng, turn, rng.uniform(300, 800), 1.0)) * np.sin(np.pi * times(turn) / turn) ** 2
    cycle = 0.5 * drum
    place(cycle, unit(noise_burst(rng, 0.3, None, 200, 0.005, 0.05)), 0)
    return _repeat(cycle, seconds)


def hair_dryer(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A hair dryer: hissing air over a motor whine, waved about."""
    whine = unit(ringing(_pick(rng, 300, 700, v) * np.arange(1, 5), 1e9, (1, 0.5, 0.3, 0.2), seconds))
    blow = unit(filtered(rng.standard_normal(samples(seconds)), 1000, None))
    return (blow + 0.4 * whine) * (1 + 0.25 * np.sin(2 * np.pi * times(seconds) / rng.uniform(1.5, 3)))


def typing(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """Typing on a keyboard."""
    rate, cycle = _pick(rng, 4, 12, v), silence(rng.uniform(2, 3))
    for at in np.cumsum(rng.exponential(1 / rate, 40)):
        place(cycle, _tick(rng, rng.uniform(2000, 4000), WOOD), at, rng.uniform(0.5, 1.0))
    return _repeat(cycle, seconds)


def helicopter(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A helicopter's rotor blades slapping the air."""
    rate = _pick(rng, 10, 25, v)
    slap = noise_burst(rng, 1 / rate, None, rng.uniform(400, 900), 0.002, 0.02)
    rotor = unit(ringing(rate * np.arange(1, 6), 1e9, 1 / np.arange(1, 6), seconds))
    return unit(_repeat(slap, seconds)) + 0.3 * rotor


def church_bell(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A church bell tolling."""
    strike_s = rng.uniform(2, 4)
    toll = struck(rng, _pick(rng, 200, 600, v), BELL, rng.uniform(1.5, 3), strike_s)
    return _repeat(toll, seconds)


def cricket(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A cricket's pulsed chirps."""
    song, chirp = _pick(rng, 3500, 6000, v), silence(rng.uniform(0.4, 1.0))
    for k in range(rng.integers(3, 6)):
        place(chirp, _tone(song, 0.02), k / 30)
    return _repeat(chirp, seconds)


def sonar_ping(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A sonar ping with its echo."""
    period = rng.uniform(2, 4)
    ping, cycle = ringing(_pick(rng, 800, 2500, v), 0.4, 1.0, 1.5), silence(period)
    place(cycle, ping, 0)
    place(cycle, ping, rng.uniform(0.3, 0.6), 0.3)
    return _repeat(cycle, seconds)


def morse_code(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A message in Morse code, repeated."""
    pitch, dot = _pick(rng, 500, 900, v), rng.uniform(0.06, 0.1)
    symbols = [_then(_tone(pitch, dot * rng.choice([1, 3])), silence(dot * rng.choice([1, 1, 3]))) for _ in range(12)]
    return _repeat(_then(*symbols, silence(7 * dot)), seconds)


def drum_loop(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A one-bar drum pattern on a loop: kick, snare, hi-hat."""
    step = 60 / _pick(rng, 80, 160, v) / 2
    bar = silence(8 * step)
    kick = np.sin(glide_phase(120, 45, 0.2)) * np.exp(-times(0.2) / 0.06)
    for k in range(8):
        if k in (0, 4) or (k == 5 and v == 2):
            place(bar, kick, k * step)
        if k in (2, 6):
            place(bar, noise_burst(rng, 0.2, 200, 5000, 0.001, 0.05), k * step)
        place(bar, noise_burst(rng, 0.05, 6000, None, 0.0005, 0.01), k * step, 0.4)
    return _repeat(bar, seconds)


def backup_beeper(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A reversing vehicle's warning beeper."""
    on = rng.uniform(0.4, 0.6)
    return _repeat(_then(_tone(_pick(rng, 900, 1300, v), on, 2), silence(on)), seconds)


def electric_hum(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """Mains hum from a transformer, swelling and fading."""
    mains = (50, 60, 50)[v] * (1 if v < 2 else 2)
    hum = _tone(mains, seconds, harmonics=rng.integers(4, 9))
    return hum * (1 + 0.5 * np.sin(2 * np.pi * times(seconds) / rng.uniform(1, 3)) ** 2)


def _plucked(rng: Rng, freq: float, seconds: float) -> np.ndarray:
    """A plucked string (Karplus-Strong): a noise burst circulating in a damped delay line."""
    delay = int(round(SAMPLE_RATE / freq))
    excitation = np.zeros(samples(seconds))
    excitation[:delay] = rng.uniform(-1, 1, delay)
    feedback = np.zeros(delay + 2)
    feedback[0], feedback[delay], feedback[delay + 1] = 1.0, -0.498, -0.498
    return signal.lfilter([1.0], feedback, excitation)


def guitar_strum(rng: Rng, v: int, seconds: float) -> np.ndarray:
    """A guitar chord strummed again and again."""
    root, cycle = _pick(rng, 80, 200, v), silence(rng.uniform(1.5, 2.5))
    for k, ratio in enumerate((1.0, 1.5, 2.0, 2.52, 3.0, 4.0)[: rng.integers(4, 7)]):
        place(cycle, _plucked(rng, root * ratio, cycle.size / SAMPLE_RATE), k * rng.uniform(0.015, 0.03))
    return _repeat(cycle, seconds)


DISTRACTOR_FAMILIES: dict[str, Callable[[Rng, int, float], np.ndarray]] = {
    fn.__name__: fn
    for fn in (
        beep, phone_ring, alarm_clock, siren_wail, siren_yelp, car_horn, music_loop, engine, fan,
        creaking_door, clock_tick, dog_bark, knocking, microwave, kettle_whistle, smoke_alarm, doorbell,
        bird_chirp, dripping_tap, metronome, heart_monitor, vacuum_cleaner, washing_machine, hair_dryer,
        typing, helicopter, church_bell, cricket, sonar_ping, morse_code, drum_loop, backup_beeper,
        electric_hum, guitar_strum,
    )
}  # fmt: skip
