"""One sound generator per object category (the default bank's target sounds).

Each generator takes a seeded ``numpy.random.Generator`` and a length in seconds and returns a mono
16 kHz clip: bouts of the object's typical activity separated by pauses, every event with its own
timing, pitch and loudness. Object-emitted sounds (toilet, sink, shower, bathtub, fireplace,
tv_monitor, gym_equipment) come from the object itself; object-related ones (chair dragged, table
knocked, drawers slid ...) are what people make by using it, as in the paper's sound collection.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from savibench.sim.sound_synthesis import (
    Rng,
    bouts,
    bubbles,
    clicks,
    envelope,
    filtered,
    gain_db,
    glide_phase,
    harmonic_tone,
    log_uniform,
    mix,
    near,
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
    wander,
)

# Mode ratios of struck bodies (approximate, they only need to sound like the material).
WOOD = (1.0, 1.58, 2.72, 3.93)
METAL = (1.0, 2.32, 3.87, 5.41, 7.10)
GLASS = (1.0, 2.76, 5.40)
VOWEL_FORMANTS = ((730, 1090, 2440), (270, 2290, 3010), (300, 870, 2240), (530, 1840, 2480),
                  (570, 840, 2410), (660, 1720, 2410))  # fmt: skip


def _noise(rng: Rng, seconds: float, low: float | None, high: float | None) -> np.ndarray:
    return unit(filtered(rng.standard_normal(samples(seconds)), low, high))


def _click(rng: Rng) -> np.ndarray:
    """The hard, bright transient at the start of a knock, chop or latch."""
    return noise_burst(rng, 0.02, 2500, None, 0.0003, 0.003)


def _thud(rng: Rng, cutoff: float, decay: float) -> np.ndarray:
    return noise_burst(rng, 6 * decay, None, cutoff, 0.003, decay)


def toilet(rng: Rng, seconds: float) -> np.ndarray:
    """Flushes: a rising rush of water, a gurgle as the bowl empties, then the long hiss of the refill."""
    track = silence(seconds)
    rush_from, rush_to, valve = rng.uniform(300, 500), rng.uniform(2000, 3000), rng.uniform(4000, 5500)
    whistle_hz = rng.uniform(800, 1500)
    at = rng.uniform(0, 3)
    while at < seconds - 1:
        rush = rng.uniform(2.0, 4.0)
        sweep = np.geomspace(near(rng, rush_from), near(rng, rush_to), 16)
        place(track, unit(shaped_noise(rng, rush, sweep, near(rng, 1.1))) * envelope(rush, 0.4 * rush, 1),
              at, gain_db(rng, -4, 0))
        gurgle = rng.uniform(1.5, 3.0)
        place(track, unit(bubbles(rng, gurgle, rng.uniform(15, 40), 90, 450)), at + 0.6 * rush, gain_db(rng, -8, -2))
        refill = rng.uniform(10, 25)
        hiss = unit(shaped_noise(rng, refill, near(rng, valve, 0.1), rng.uniform(0.2, 0.5)))
        whistle = unit(ringing(near(rng, whistle_hz, 0.05), 1e9, 1.0, refill)) * wander(rng, refill, 3, 0.3, 1.0)
        place(track, (0.5 * hiss + whistle) * envelope(refill, 0.5, 1.0), at + rush, gain_db(rng, -6, -2))
        at += rush + refill + rng.uniform(0.3, 1.5)
    return track


def fireplace(rng: Rng, seconds: float) -> np.ndarray:
    """A wood fire: crackle of varying density and sharp sap pops over a low, fluctuating rumble."""
    roar = rng.uniform(70, 140)
    rumble = unit(shaped_noise(rng, seconds, wander(rng, seconds, 0.3, 0.7 * roar, 1.3 * roar), 1.0))
    track = rumble * wander(rng, seconds, 0.5, 0.1, 0.6)
    track += 0.5 * unit(clicks(rng, seconds, wander(rng, seconds, 0.4, 1, 30), 600, 7000))
    for at in rng.uniform(0, seconds, rng.poisson(0.4 * seconds)):
        pop = noise_burst(rng, 0.05, 300, 4000, 0.0005, rng.uniform(0.003, 0.01))
        place(track, unit(pop), at, gain_db(rng, -6, 6))
    for at, length in bouts(rng, seconds, (1, 3), (8, 25)):
        place(track, unit(shaped_noise(rng, length, rng.uniform(3500, 6000), 0.3)) * envelope(length, 0.3, 0.5),
              at, gain_db(rng, -18, -10))
    return track


def _speech(rng: Rng, seconds: float, voice_hz: float) -> np.ndarray:
    """Speech-like babble: voiced syllables through vowel formants, some with a hissing consonant."""
    track = silence(seconds)
    at = 0.0
    while at < seconds - 0.4:
        length = rng.uniform(0.12, 0.3)
        pitch = near(rng, voice_hz)
        cycles = glide_phase(pitch, pitch * rng.uniform(0.8, 1.15), length) / (2 * np.pi)
        source = 2 * (cycles % 1.0) - 1  # a sawtooth: the buzz of the vocal folds
        formants = np.array(VOWEL_FORMANTS[rng.integers(len(VOWEL_FORMANTS))]) * near(rng, 1.0, 0.1)
        voiced = sum(g * filtered(source, f * 0.9, f * 1.1) for f, g in zip(formants, (1.0, 0.6, 0.3), strict=True))
        if rng.random() < 0.4:
            place(track, unit(noise_burst(rng, 0.08, 3000, 7000, 0.01, 0.03)), at - 0.05, 0.3)
        place(track, unit(voiced) * envelope(length, 0.02, 0.05), at, gain_db(rng, -6, 0))
        at += length + (rng.uniform(0.15, 0.5) if rng.random() < 0.2 else rng.uniform(0.01, 0.06))
    return track


def _music(rng: Rng, seconds: float) -> np.ndarray:
    """A simple tune: melody notes of a scale, a bass note per bar, kick drum and hi-hat."""
    track = silence(seconds)
    beat, root = 60 / rng.uniform(80, 140), rng.uniform(130, 260)
    scale = np.array((0, 2, 4, 5, 7, 9, 11) if rng.random() < 0.5 else (0, 2, 3, 5, 7, 8, 10))
    for step, at in enumerate(np.arange(0, seconds - 0.5, beat / 2)):
        if rng.random() < 0.8:
            note = root * 2 ** ((scale[rng.integers(7)] + 12 * rng.integers(0, 2)) / 12)
            place(track, harmonic_tone(note, beat, 5, 0.4 * beat), at, gain_db(rng, -8, 0))
        if step % 8 == 0:
            place(track, harmonic_tone(root / 2, 4 * beat, 3, 1.5 * beat), at, 0.8)
        if step % 2 == 0:
            kick = np.sin(glide_phase(120, 45, 0.15))
            place(track, kick * np.exp(-times(0.15) / 0.05), at, 0.8)
        place(track, noise_burst(rng, 0.03, 6000, None, 0.0005, 0.008), at, 0.3)
    return track


def tv_monitor(rng: Rng, seconds: float) -> np.ndarray:
    """A television: programmes of talk, of music, and of talk over music, through a small speaker."""
    track = silence(seconds)
    voices = rng.uniform(90, 140), rng.uniform(170, 240)
    for at, length in bouts(rng, seconds, (2, 6), (0.2, 1.0)):
        talk, tune = [(True, False), (False, True), (True, True)][rng.choice(3, p=(0.5, 0.2, 0.3))]
        sound = unit(_speech(rng, length, voices[rng.integers(2)])) if talk else silence(length)
        if tune:
            sound = sound + unit(_music(rng, length)) * (0.3 if talk else 1.0)
        place(track, sound * envelope(length, 0.05, 0.1), at, gain_db(rng, -6, 0))
    return filtered(track, 150, 7000)


def sink(rng: Rng, seconds: float) -> np.ndarray:
    """A tap running into a basin: a fluttering stream with bubbles, turned on and off, drips between."""
    stream_hz = rng.uniform(1500, 2500)
    track = 0.1 * unit(bubbles(rng, seconds, 0.8, 700, 2000))
    for at, length in bouts(rng, seconds, (2, 10), (0.3, 2)):
        centre = wander(rng, length, 1.0, 0.7 * stream_hz, 1.3 * stream_hz)
        stream = unit(shaped_noise(rng, length, centre, near(rng, 1.0)))
        stream *= 1 + 0.4 * unit(filtered(rng.standard_normal(samples(length)), None, 20))
        stream += 0.6 * unit(bubbles(rng, length, rng.uniform(30, 100), 400, 3000))
        place(track, stream * envelope(length, 0.2, 0.3), at, gain_db(rng, -6, 0))
    return track


def shower(rng: Rng, seconds: float) -> np.ndarray:
    """A shower: broadband spray with droplet spatter, swaying as a body moves through it; short pauses."""
    track = silence(seconds)
    spray_hz = rng.uniform(3500, 5000)
    for at, length in bouts(rng, seconds, (12, 40), (0.5, 2)):
        spray = unit(shaped_noise(rng, length, wander(rng, length, 0.3, 0.8 * spray_hz, 1.2 * spray_hz), 2.2))
        spatter = unit(clicks(rng, length, rng.uniform(300, 900), 800, 7000))
        sway = wander(rng, length, 1.5, 0.4, 1.0)
        place(track, (spray + 0.4 * spatter) * sway * envelope(length, 0.3, 0.5), at, gain_db(rng, -4, 0))
    return track


def bathtub(rng: Rng, seconds: float) -> np.ndarray:
    """A tub filling: a deep pour whose pitch climbs as the water rises, low gurgles, then sloshing."""
    track = silence(seconds)
    empty_hz, full_hz = rng.uniform(250, 350), rng.uniform(550, 700)
    for at, length in bouts(rng, seconds, (8, 25), (0.5, 2)):
        rise = np.geomspace(near(rng, empty_hz), near(rng, full_hz), 8)
        pour = unit(shaped_noise(rng, length, rise, near(rng, 1.1))) + 0.6 * _noise(rng, length, None, 150)
        pour += 0.5 * unit(bubbles(rng, length, rng.uniform(20, 50), 120, 700))
        place(track, pour * envelope(length, 0.5, 0.5), at, gain_db(rng, -4, 0))
        for slosh in at + length + rng.uniform(0, 2, rng.integers(0, 4)):
            splash = noise_burst(rng, 0.8, 200, 1500, rng.uniform(0.03, 0.1), rng.uniform(0.1, 0.25))
            place(track, unit(splash), slosh, gain_db(rng, -10, -2))
    return track


def counter(rng: Rng, seconds: float) -> np.ndarray:
    """Work at a kitchen counter: quick runs of knife chops on a board, plates and bowls clattering."""
    track = silence(seconds)
    board, crockery = rng.uniform(150, 250), rng.uniform(1200, 2500)
    for at, length in bouts(rng, seconds, (1.5, 6), (0.2, 1.0)):
        hits = np.arange(at, at + length, 1 / rng.uniform(4, 7))
        for hit in hits + rng.normal(0, 0.02, hits.size):
            chop = mix(unit(struck(rng, near(rng, board), WOOD, 0.03, 0.15)), unit(_click(rng)))
            place(track, chop, hit, gain_db(rng, -6, 0))
    for hit in rng.uniform(0, seconds, rng.poisson(0.6 * seconds)):
        place(track, unit(struck(rng, near(rng, crockery, 0.3), GLASS, 0.1, 0.4)), hit, gain_db(rng, -14, -4))
    return track


def gym_equipment(rng: Rng, seconds: float) -> np.ndarray:
    """Gym machines: a treadmill's motor hum and belt whine, footfalls while someone runs on it, and
    weight plates clanking between runs."""
    motor, whine, plate_hz = rng.uniform(50, 80), rng.uniform(700, 1200), rng.uniform(250, 400)
    hum = unit(ringing(motor * np.arange(1, 7), 1e9, 1 / np.arange(1, 7), seconds))
    hum += 0.3 * unit(ringing(whine, 1e9, 1.0, seconds))
    track = 0.3 * hum * wander(rng, seconds, 0.3, 0.6, 1.0)
    for at, length in bouts(rng, seconds, (2, 6), (0.2, 1.0)):
        if rng.random() < 0.6:
            for step in np.arange(at, at + length, 1 / rng.uniform(2.2, 3.2)):
                place(track, unit(_thud(rng, rng.uniform(150, 300), 0.05)), step, gain_db(rng, -4, 0))
        else:
            clanks = np.arange(at, at + length, 0.8)
            for clank in clanks + rng.uniform(-0.2, 0.4, clanks.size):
                plate = mix(unit(struck(rng, near(rng, plate_hz), METAL, 0.4, 1.2)), unit(_click(rng)))
                place(track, plate, clank, gain_db(rng, -8, 0))
    return track


def chair(rng: Rng, seconds: float) -> np.ndarray:
    """A chair moved about: legs dragged over the floor in stick-slip scrapes, a knock as it is set
    down, sometimes the creak of someone sitting."""
    track = silence(seconds)
    floor_hz, drag_hz, leg_hz = rng.uniform(900, 1600), rng.uniform(30, 70), rng.uniform(250, 500)
    for at, length in bouts(rng, seconds, (0.6, 2.0), (0.2, 0.8)):
        scrape = stick_slip(rng, length, (near(rng, drag_hz, 0.4), near(rng, drag_hz, 0.4)), rng.uniform(0.2, 0.5),
                            near(rng, floor_hz))
        scrape = unit(scrape) + 0.5 * _noise(rng, length, 0.8 * floor_hz, 3 * floor_hz) * envelope(length, 0.05, 0.1)
        place(track, scrape, at, gain_db(rng, -6, 0))
        place(track, unit(struck(rng, near(rng, leg_hz), WOOD, 0.04, 0.25)), at + length, gain_db(rng, -8, 0))
        if rng.random() < 0.3:
            creak = stick_slip(rng, rng.uniform(0.2, 0.5), (rng.uniform(100, 250), rng.uniform(100, 250)), 0.05,
                               near(rng, 2 * leg_hz))
            place(track, unit(creak), at + length + 0.3, gain_db(rng, -12, -4))
    return track


def stool(rng: Rng, seconds: float) -> np.ndarray:
    """A metal-legged stool: short, bright scrapes on tile, swivel squeaks, feet knocking the rung."""
    track = silence(seconds)
    leg_hz, drag_hz, squeak_hz = rng.uniform(2500, 4000), rng.uniform(100, 180), rng.uniform(700, 1000)
    for at, length in bouts(rng, seconds, (0.2, 0.9), (0.1, 0.8)):
        rate = (near(rng, drag_hz, 0.3), near(rng, drag_hz, 0.3))
        place(track, unit(stick_slip(rng, length, rate, rng.uniform(0.1, 0.3), near(rng, leg_hz))), at,
              gain_db(rng, -6, 0))
        if rng.random() < 0.35:
            squeak = stick_slip(rng, rng.uniform(0.2, 0.6), (near(rng, squeak_hz), near(rng, squeak_hz)), 0.01,
                                near(rng, 2 * squeak_hz))
            place(track, unit(squeak), at + length + 0.2, gain_db(rng, -12, -4))
        if rng.random() < 0.35:
            place(track, unit(struck(rng, near(rng, leg_hz), METAL, 0.08, 0.3)), at - 0.3, gain_db(rng, -10, -2))
    return track


def table(rng: Rng, seconds: float) -> np.ndarray:
    """A wooden table knocked on in small groups of raps, and cups or objects set down on it."""
    track = silence(seconds)
    top_hz, cup_hz = rng.uniform(300, 500), rng.uniform(2500, 4000)
    for at, _ in bouts(rng, seconds, (0.3, 1.0), (0.1, 0.5)):
        if rng.random() < 0.7:
            gap = rng.uniform(0.1, 0.25)
            for k in range(rng.integers(3, 8)):
                knock = mix(unit(struck(rng, near(rng, top_hz), WOOD, 0.06, 0.3)), 0.5 * unit(_thud(rng, 600, 0.01)))
                place(track, knock, at + k * gap * rng.uniform(0.9, 1.1), gain_db(rng, -6, 0))
        else:
            cup = mix(unit(struck(rng, near(rng, cup_hz), GLASS, 0.05, 0.3)), unit(_thud(rng, 400, 0.02)))
            place(track, cup, at, gain_db(rng, -10, -2))
    return track


def picture(rng: Rng, seconds: float) -> np.ndarray:
    """Hanging a picture: a hammer tapping in a nail, the wire scraping over it, the frame bumping and
    tapping against the wall."""
    track = silence(seconds)
    nail_hz, frame_hz, glass_hz = rng.uniform(4000, 6500), rng.uniform(400, 700), rng.uniform(2000, 3000)
    for at, length in bouts(rng, seconds, (1, 4), (0.2, 0.8)):
        task = rng.random()
        if task < 0.75:
            for hit in np.arange(at, at + length, rng.uniform(0.25, 0.5)):
                tap = mix(unit(struck(rng, near(rng, nail_hz), METAL, 0.1, 0.4)), 0.6 * unit(_thud(rng, 400, 0.015)))
                place(track, tap, hit, gain_db(rng, -6, 0))
        elif task < 0.9:
            wire = stick_slip(rng, min(length, 0.5), (200, 400), 0.3, near(rng, nail_hz))
            place(track, unit(wire), at, gain_db(rng, -12, -4))
            for bump in at + 0.5 + rng.uniform(0, 1, rng.integers(1, 4)):
                place(track, unit(struck(rng, near(rng, frame_hz), WOOD, 0.03, 0.2)), bump, gain_db(rng, -10, -2))
        else:
            for tap in at + np.sort(rng.uniform(0, 1, rng.integers(2, 5))):
                place(track, unit(struck(rng, near(rng, glass_hz), GLASS, 0.015, 0.1)), tap, gain_db(rng, -12, -4))
    return track


def cabinet(rng: Rng, seconds: float) -> np.ndarray:
    """A cabinet door: the latch clicks, the hinge creaks open, things are moved inside, the hinge creaks
    again and the door thumps shut."""
    track = silence(seconds)
    hinge_hz, door_hz, panel_hz = rng.uniform(300, 600), rng.uniform(600, 1200), rng.uniform(100, 180)
    at = rng.uniform(0, 2)
    while at < seconds - 1:
        creak_s, pitch = rng.uniform(0.6, 1.5), (near(rng, hinge_hz, 0.2), near(rng, 1.6 * hinge_hz, 0.2))
        if rng.random() < 0.5:
            pitch = pitch[::-1]
        opening = stick_slip(rng, creak_s, pitch, rng.uniform(0.02, 0.1), near(rng, door_hz))
        closing = stick_slip(rng, creak_s, pitch[::-1], rng.uniform(0.02, 0.1), near(rng, door_hz))
        latch = mix(unit(struck(rng, rng.uniform(2500, 3500), METAL, 0.005, 0.03)), unit(_click(rng)))
        place(track, latch, at, gain_db(rng, -10, -4))
        place(track, unit(opening), at + 0.03, gain_db(rng, -8, 0))
        inside = rng.uniform(0.2, 1.0)
        for clink in at + creak_s + rng.uniform(0, inside, rng.integers(0, 4)):
            place(track, unit(struck(rng, log_uniform(rng, 1500, 4000), GLASS, 0.04, 0.2)), clink,
                  gain_db(rng, -16, -8))
        place(track, unit(closing), at + creak_s + inside, gain_db(rng, -8, 0))
        shut = at + 2 * creak_s + inside
        thump = mix(unit(struck(rng, near(rng, panel_hz), WOOD, 0.08, 0.4)), unit(_thud(rng, 500, 0.03)))
        place(track, thump, shut, gain_db(rng, -4, 0))
        place(track, latch, shut + 0.02, gain_db(rng, -12, -6))
        at = shut + rng.uniform(0.2, 1.0)
    return track


def cushion(rng: Rng, seconds: float) -> np.ndarray:
    """A cushion patted and plumped: runs of soft, low thuds with a little fabric swish, squeezes of air."""
    track = silence(seconds)
    cutoff, pat_rate = rng.uniform(200, 320), rng.uniform(2.5, 4)
    for at, length in bouts(rng, seconds, (0.6, 3), (0.2, 1.0)):
        for hit in np.arange(at, at + length, 1 / near(rng, pat_rate)):
            pat = noise_burst(rng, 0.4, None, near(rng, cutoff), rng.uniform(0.004, 0.01), rng.uniform(0.04, 0.12))
            swish = noise_burst(rng, 0.1, 1000, 4000, 0.01, 0.03)
            place(track, mix(unit(pat), 0.15 * unit(swish)), hit, gain_db(rng, -6, 0))
        if rng.random() < 0.3:
            squeeze = rng.uniform(0.3, 0.8)
            place(track, unit(shaped_noise(rng, squeeze, 250, 1.0)) * envelope(squeeze, 0.1, 0.2), at + length,
                  gain_db(rng, -14, -6))
    return track


def sofa(rng: Rng, seconds: float) -> np.ndarray:
    """Sitting down and shifting on a sofa: the cushion sighs out air, springs ring faintly, the frame creaks."""
    track = silence(seconds)
    air_hz, spring_hz, frame_hz = rng.uniform(200, 400), rng.uniform(200, 350), rng.uniform(400, 800)
    for at, length in bouts(rng, seconds, (0.5, 1.5), (0.2, 1.2)):
        fall = np.geomspace(near(rng, 1.5 * air_hz), near(rng, 0.6 * air_hz), 4)
        squish = unit(shaped_noise(rng, length, fall, 1.0)) * envelope(length, rng.uniform(0.05, 0.3), 0.6 * length)
        place(track, squish, at, gain_db(rng, -6, 0))
        place(track, unit(struck(rng, near(rng, spring_hz), METAL, 0.3, 1.0)), at, gain_db(rng, -20, -10))
        if rng.random() < 0.6:
            rate = (rng.uniform(50, 140), rng.uniform(50, 140))
            creak = stick_slip(rng, rng.uniform(0.3, 0.8), rate, 0.15, near(rng, frame_hz))
            place(track, unit(creak), at + rng.uniform(0, length), gain_db(rng, -12, -4))
    return track


def bed(rng: Rng, seconds: float) -> np.ndarray:
    """A bed in use: springs squeaking and ringing in rhythmic bounces over mattress thuds, sheets
    rustling as someone moves."""
    squeak_hz, spring_hz, coil_hz = rng.uniform(450, 800), rng.uniform(400, 900), rng.uniform(1000, 2000)
    track = 0.15 * _noise(rng, seconds, 1500, 6000) * wander(rng, seconds, 4, 0, 1) ** 2
    for at, length in bouts(rng, seconds, (2, 8), (0.3, 1.2)):
        for bounce in np.arange(at, at + length, 1 / rng.uniform(1, 2.2)):
            pitch = near(rng, squeak_hz)
            squeak = stick_slip(rng, rng.uniform(0.12, 0.3), (pitch, pitch * rng.uniform(0.8, 1.3)), 0.03,
                                near(rng, coil_hz))
            spring = unit(struck(rng, near(rng, spring_hz), METAL, 0.25, 0.6))
            place(track, mix(unit(squeak), 0.3 * spring, 0.5 * unit(_thud(rng, 150, 0.06))), bounce,
                  gain_db(rng, -6, 0))
    return track


def chest_of_drawers(rng: Rng, seconds: float) -> np.ndarray:
    """Drawers opened and shut: wood sliding on wood in a rough stick-slip rumble, a thump at the end of
    the travel, the handle rattling."""
    track = silence(seconds)
    runner_hz, slide_hz, body_hz, handle_hz = (rng.uniform(150, 300), rng.uniform(20, 35), rng.uniform(120, 250),
                                               rng.uniform(2000, 3000))
    at = rng.uniform(0, 2)
    while at < seconds - 1:
        for closing in (False, True):
            slide_s = rng.uniform(0.4, 1.1)
            slide = unit(stick_slip(rng, slide_s, (near(rng, slide_hz, 0.3), near(rng, slide_hz, 0.3)), 0.5,
                                    near(rng, runner_hz), ring=0.01))
            slide += 0.5 * _noise(rng, slide_s, 0.7 * runner_hz, 3 * runner_hz) * envelope(slide_s, 0.1, 0.1)
            place(track, slide, at, gain_db(rng, -6, 0))
            thump = mix(unit(struck(rng, near(rng, body_hz), WOOD, 0.1, 0.5)), unit(_thud(rng, 300, 0.04)))
            place(track, thump, at + slide_s, gain_db(rng, -4, 0) if closing else gain_db(rng, -12, -6))
            for tick in at + slide_s + rng.uniform(0, 0.1, rng.integers(2, 5)):
                place(track, unit(struck(rng, near(rng, handle_hz), METAL, 0.01, 0.05)), tick, gain_db(rng, -14, -8))
            at += slide_s + rng.uniform(0.3, 1.5)
        at += rng.uniform(0.2, 1.5)
    return track


def plant(rng: Rng, seconds: float) -> np.ndarray:
    """A house plant tended: water poured from a can onto the soil while the leaves rustle in grainy
    bursts as they are moved aside, now and then a mister."""
    track = silence(seconds)
    leaves_hz, pour_hz = rng.uniform(2500, 3500), rng.uniform(1200, 1800)
    for at, length in bouts(rng, seconds, (1, 4), (0.2, 0.8)):
        pour = unit(shaped_noise(rng, length, wander(rng, length, 1, 0.8 * pour_hz, 1.2 * pour_hz), 0.6))
        pour += 0.5 * unit(bubbles(rng, length, rng.uniform(30, 80), 600, 2500))
        pour += 0.3 * unit(clicks(rng, length, rng.uniform(10, 30), 300, 1200))
        rate = rng.uniform(50, 300) * wander(rng, length, 2, 0.0, 1.0)
        pour += rng.uniform(0.3, 1.0) * unit(clicks(rng, length, rate, near(rng, leaves_hz), 8000))
        place(track, pour * envelope(length, 0.2, 0.3), at, gain_db(rng, -6, 0))
        if rng.random() < 0.15:
            place(track, unit(noise_burst(rng, 0.5, 3000, None, 0.01, 0.15)), at + length, gain_db(rng, -8, 0))
    return track


def towel(rng: Rng, seconds: float) -> np.ndarray:
    """A towel in use: cloth rubbed in strokes, now and then shaken out with a whoosh and a snap."""
    track = silence(seconds)
    pile_low, pile_high, stroke_hz = rng.uniform(400, 700), rng.uniform(2500, 3500), rng.uniform(2.5, 4)
    for at, length in bouts(rng, seconds, (1, 3), (0.2, 0.8)):
        strokes = np.abs(np.sin(np.pi * near(rng, stroke_hz) * times(length))) ** rng.uniform(1, 3)
        cloth = _noise(rng, length, near(rng, pile_low), near(rng, pile_high))
        place(track, cloth * strokes * envelope(length, 0.1, 0.2), at, gain_db(rng, -8, 0))
        if rng.random() < 0.2:
            whoosh_s = rng.uniform(0.2, 0.4)
            whoosh = unit(shaped_noise(rng, whoosh_s, rng.uniform(200, 800), 1.0)) * envelope(whoosh_s, 0.1, 0.1)
            place(track, whoosh, at + length, gain_db(rng, -8, -2))
            place(track, unit(noise_burst(rng, 0.05, 300, None, 0.0005, 0.01)), at + length + whoosh_s,
                  gain_db(rng, -4, 0))
    return track


def seating(rng: Rng, seconds: float) -> np.ndarray:
    """Leather seats: the stretching creak of the upholstery as someone settles, squeaks, soft thuds."""
    track = silence(seconds)
    hide_hz, creak_hz = rng.uniform(500, 900), rng.uniform(60, 140)
    for at, length in bouts(rng, seconds, (0.2, 0.9), (0.1, 1.0)):
        rate = (near(rng, creak_hz, 0.4), near(rng, creak_hz, 0.4))
        creak = stick_slip(rng, length, rate, rng.uniform(0.02, 0.08), near(rng, hide_hz))
        place(track, unit(creak), at, gain_db(rng, -6, 0))
        if rng.random() < 0.3:
            squeak = stick_slip(rng, rng.uniform(0.1, 0.3), (rng.uniform(300, 700), rng.uniform(300, 700)), 0.01,
                                near(rng, 2 * hide_hz))
            place(track, unit(squeak), at + length, gain_db(rng, -12, -4))
        if rng.random() < 0.3:
            place(track, unit(_thud(rng, 200, 0.08)), at, gain_db(rng, -10, -2))
    return track


def clothes(rng: Rng, seconds: float) -> np.ndarray:
    """Clothes handled: fabric rustling as garments are folded, zips pulled in quick tooth-click runs,
    hangers clinking on a rail."""
    track = silence(seconds)
    zip_hz, teeth_hz, hanger_hz = rng.uniform(3000, 5000), rng.uniform(250, 450), rng.uniform(2500, 4000)
    for at, length in bouts(rng, seconds, (0.5, 2.5), (0.1, 0.6)):
        rustle = _noise(rng, length, 1500, 5000) * wander(rng, length, 8, 0, 1) ** 2
        place(track, rustle * envelope(length, 0.1, 0.2), at, gain_db(rng, -8, 0))
        if rng.random() < 0.65:
            zip_s = rng.uniform(0.3, 1.0)
            teeth = stick_slip(rng, zip_s, (near(rng, teeth_hz, 0.4), near(rng, teeth_hz, 0.4)), 0.05,
                               near(rng, zip_hz), ring=0.001)
            place(track, unit(teeth), at + rng.uniform(0, length), gain_db(rng, -6, 0))
        if rng.random() < 0.25:
            for clink in at + np.sort(rng.uniform(0, 0.4, rng.integers(2, 4))):
                place(track, unit(struck(rng, near(rng, hanger_hz), METAL, 0.1, 0.4)), clink, gain_db(rng, -10, -2))
    return track


CATEGORY_SOUNDS: dict[str, Callable[[Rng, float], np.ndarray]] = {
    "chair": chair, "table": table, "picture": picture, "cabinet": cabinet, "cushion": cushion,
    "sofa": sofa, "bed": bed, "chest_of_drawers": chest_of_drawers, "plant": plant, "sink": sink,
    "toilet": toilet, "stool": stool, "towel": towel, "tv_monitor": tv_monitor, "shower": shower,
    "bathtub": bathtub, "counter": counter, "fireplace": fireplace, "gym_equipment": gym_equipment,
    "seating": seating, "clothes": clothes,
}  # fmt: skip
