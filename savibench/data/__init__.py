"""Offline datasets for supervised training: labelled sounding steps (:mod:`savibench.data.audio_pairs`)."""

from savibench.data.audio_pairs import AudioPairs, AudioPairsSpec, build_audio_pairs, load_audio_pairs

__all__ = ["AudioPairs", "AudioPairsSpec", "build_audio_pairs", "load_audio_pairs"]
