"""The sound bank: deterministic synthesis, clip and split sizes, the learnability contract, and
loading (and rejecting) a user's own bank."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.io import wavfile
from typer.testing import CliRunner

from savibench.errors import SavibenchError
from savibench.sim.semantics import CATEGORIES
from savibench.sim.sounds import (
    SPLITS,
    build_sound_bank,
    category_clip,
    distractor_family,
    load_sound_bank,
    read_wav,
    synthetic_bank_dir,
)

SR = 16_000


@pytest.fixture(scope="module")
def bank():
    """The default synthetic bank, built (on two processes, as the CLI does) and cached once."""
    return build_sound_bank(seed=0)


def test_same_seed_gives_identical_sounds_and_another_seed_different_ones(bank):
    clip = category_clip("clothes", 0)
    assert np.array_equal(clip, category_clip("clothes", 0))
    assert not np.array_equal(clip[: 20 * SR], category_clip("clothes", 1)[: 20 * SR])
    assert all(np.array_equal(a, b) for a, b in zip(distractor_family("doorbell", 0).values(),
                                                    distractor_family("doorbell", 0).values(), strict=True))
    assert not np.array_equal(distractor_family("doorbell", 0)["doorbell_1"],
                              distractor_family("doorbell", 1)["doorbell_1"])
    # What the cache holds, read back from disk, is exactly what synthesis makes.
    cached = load_sound_bank(seed=0)
    assert cached is not bank and cached.content_hash == bank.content_hash
    assert np.array_equal(cached.clip("clothes", "test"), np.split(clip, 3)[2])


def test_each_category_clip_lasts_60_to_100_s_in_three_equal_whole_second_thirds(bank):
    for category in CATEGORIES:
        lengths = {bank.clip(category, split).size for split in SPLITS}
        assert len(lengths) == 1, category
        third = lengths.pop()
        assert third % SR == 0 and 60 <= 3 * third / SR <= 100, (category, third / SR)
        assert bank.clip(category, "train").dtype == np.float32
        assert 0.0 < np.abs(bank.clip(category, "train")).max() <= 0.9


def test_thirds_are_different_waveforms(bank):
    for category in CATEGORIES:
        train, test = bank.clip(category, "train"), bank.clip(category, "test")
        snippet = test[5 * SR : 7 * SR]
        match = signal.correlate(train, snippet, mode="valid", method="fft")
        energy = np.sqrt(signal.correlate(train**2, np.ones(snippet.size), mode="valid", method="fft").clip(1e-12))
        best = np.max(np.abs(match) / (energy * np.linalg.norm(snippet)))
        assert best < 0.5, f"{category}: a stretch of the test third is a copy of the train third ({best:.2f})"


def test_102_distractors_split_73_11_18_with_unique_names_and_varied_test_kinds(bank):
    names = {split: bank.distractor_names(split) for split in SPLITS}
    assert {split: len(n) for split, n in names.items()} == {"train": 73, "val": 11, "test": 18}
    everything = [name for split in SPLITS for name in names[split]]
    assert len(set(everything)) == 102
    for split in ("val", "test"):
        kinds = {name.rsplit("_", 1)[0] for name in names[split]}
        assert len(kinds) == len(names[split]), f"{split} repeats a distractor family"
    for name in everything:
        wave = bank.distractor(name)
        assert wave.size == 10 * SR and np.sqrt(np.mean(wave**2)) > 0.01, name
        assert bank.distractor_split(name) in SPLITS
    assert not np.array_equal(bank.distractor("phone_ring_1"), bank.distractor("phone_ring_2"))


def _window_spectra(wave: np.ndarray) -> np.ndarray:
    """Mean log power spectrum of each 1-s window."""
    windows = wave[: wave.size // SR * SR].reshape(-1, SR)
    _, _, stft = signal.stft(windows, fs=SR, nperseg=512, axis=-1)
    return np.log(np.abs(stft) ** 2 + 1e-10).mean(axis=-1)


def test_categories_are_learnable_but_not_trivially_separable(bank):
    """A nearest-centroid classifier fitted on the train thirds' windows recognises the test thirds'."""
    centroids = np.stack([_window_spectra(bank.clip(c, "train")).mean(axis=0) for c in CATEGORIES])
    correct = total = 0
    for index, category in enumerate(CATEGORIES):
        spectra = _window_spectra(bank.clip(category, "test"))
        guesses = np.argmin(((spectra[:, None, :] - centroids[None]) ** 2).sum(axis=-1), axis=1)
        correct += int((guesses == index).sum())
        total += len(guesses)
    accuracy = correct / total
    print(f"nearest-centroid accuracy on unheard thirds: {accuracy:.1%}")
    assert 0.60 <= accuracy <= 0.95, accuracy


def test_bank_rejects_unknown_names_and_hands_out_read_only_clips(bank):
    with pytest.raises(SavibenchError, match="Did you mean 'toilet'"):
        bank.clip("toliet", "train")
    with pytest.raises(SavibenchError, match="unknown sound split"):
        bank.clip("toilet", "training")
    with pytest.raises(SavibenchError, match="distractor"):
        bank.distractor("no_such_sound")
    with pytest.raises(SavibenchError, match="unknown sound split"):
        bank.distractor_names("dev")
    with pytest.raises(ValueError):
        bank.clip("toilet", "train")[0] = 1.0
    assert bank.sample_rate == SR and bank.source == "synthetic-v1 seed 0"
    assert len(bank.content_hash) == 16 and int(bank.content_hash, 16) >= 0
    assert (synthetic_bank_dir(0) / "test" / "toilet.wav").is_file()


def _tone(seconds: float, rate: int, channels: int = 1) -> np.ndarray:
    t = np.arange(int(seconds * rate)) / rate
    wave = (0.3 * np.sin(2 * np.pi * 440 * t) * 32767).astype(np.int16)
    return wave if channels == 1 else np.stack([wave] * channels, axis=1)


@pytest.fixture
def user_bank(tmp_path):
    """A complete user bank at 44.1 kHz: 2.5 s of tone per category and split."""
    for split in SPLITS:
        (tmp_path / split).mkdir()
        for category in CATEGORIES:
            wavfile.write(tmp_path / split / f"{category}.wav", 44_100, _tone(2.5, 44_100))
    return tmp_path


def test_user_bank_at_44_1_khz_loads_resampled_with_synthetic_distractors(user_bank, bank):
    mine = load_sound_bank(user_bank)
    clip = mine.clip("bed", "val")
    assert clip.dtype == np.float32 and clip.size == 2 * SR  # 2.5 s, trimmed to whole seconds
    spectrum = np.abs(np.fft.rfft(clip))
    assert abs(np.argmax(spectrum) * SR / clip.size - 440) < 2  # same pitch after resampling
    assert str(user_bank) in mine.source and mine.content_hash != bank.content_hash
    assert mine.distractor_names("test") == bank.distractor_names("test")


def test_user_bank_with_its_own_distractors(user_bank):
    for split in SPLITS:
        (user_bank / "distractors" / split).mkdir(parents=True)
        wavfile.write(user_bank / "distractors" / split / f"hum_{split}.wav", 8_000, _tone(3, 8_000))
    mine = load_sound_bank(user_bank)
    assert mine.distractor_names("val") == ["hum_val"] and mine.distractor_split("hum_test") == "test"
    assert mine.distractor("hum_train").size == 3 * SR and mine.source == str(user_bank)


def _missing(path):
    path.unlink()


def _corrupt(path):
    path.write_bytes(b"RIFF\x10\x00\x00\x00WAVEjunk" + bytes(30))


def _stereo(path):
    wavfile.write(path, 44_100, _tone(2.5, 44_100, channels=2))


def _silent(path):
    wavfile.write(path, 44_100, np.zeros(3 * 44_100, dtype=np.int16))


def _short(path):
    wavfile.write(path, 44_100, _tone(1.0, 44_100))


@pytest.mark.parametrize(("spoil", "problem"), [(_missing, "missing"), (_corrupt, "not a readable WAV"),
                                                (_stereo, "2 channels"), (_silent, "silent"), (_short, "1.00 s long")])
def test_broken_user_bank_is_rejected_naming_the_file(user_bank, spoil, problem):
    spoil(user_bank / "test" / "shower.wav")
    with pytest.raises(SavibenchError, match=problem) as error:
        load_sound_bank(user_bank)
    message = str(error.value)
    assert "shower.wav" in message and "\n" not in message


def test_user_bank_rejects_a_misspelt_category_file_and_a_missing_folder(user_bank, tmp_path):
    (user_bank / "train" / "chiar.wav").write_bytes((user_bank / "train" / "chair.wav").read_bytes())
    with pytest.raises(SavibenchError, match="chiar.wav.*Did you mean 'chair'"):
        load_sound_bank(user_bank)
    with pytest.raises(SavibenchError, match="not a directory"):
        load_sound_bank(tmp_path / "nowhere")


def test_read_wav_keeps_float_files_and_mono_columns(tmp_path):
    path = tmp_path / "float.wav"
    wave = (0.5 * np.sin(np.arange(3 * SR) / 10)).astype(np.float32)
    wavfile.write(path, SR, wave[:, None])
    assert np.array_equal(read_wav(path), wave)


def test_cli_lists_and_exports_sounds(bank, tmp_path):
    from savibench.cli.sounds import app

    runner = CliRunner()
    listing = runner.invoke(app, ["list", "--split", "test"])
    assert listing.exit_code == 0, listing.output
    assert "tv_monitor" in listing.output and "distractor" in listing.output
    out = tmp_path / "flush.wav"
    exported = runner.invoke(app, ["export", "--category", "toilet", "--split", "test", "--out", str(out)])
    assert exported.exit_code == 0, exported.output
    assert np.array_equal(read_wav(out), bank.clip("toilet", "test"))
    name = bank.distractor_names("val")[0]
    exported = runner.invoke(app, ["export", "--distractor", name, "--out", str(tmp_path / "d.wav")])
    assert exported.exit_code == 0 and np.array_equal(read_wav(tmp_path / "d.wav"), bank.distractor(name))
    refused = runner.invoke(app, ["export", "--category", "toilet", "--out", str(out)])
    assert isinstance(refused.exception, SavibenchError)
