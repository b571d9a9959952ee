"""Synthetic ALFRED roots: real layout and schema, rendered rooms, masks and instructions that agree with the pixels."""

from alfredfc.synth.root import SynthEpisode, SynthSummary, generate_root

__all__ = ["SynthEpisode", "SynthSummary", "generate_root"]
