"""Bandwidth traces: loaders for both HSDPA formats and a seeded synthetic generator."""

from sim.traces.loaders import is_trace_file, load_trace, load_trace_dir, save_trace
from sim.traces.locations import default_hsdpa_dir, hsdpa_missing_message
from sim.traces.markov import MarkovTraceModel, fit_markov_model, load_model, save_model
from sim.traces.sets import (
    heldout_traces,
    hsdpa_heldout,
    hsdpa_split,
    training_mixture,
    training_traces,
)
from sim.traces.trace import BandwidthTrace

__all__ = [
    "BandwidthTrace",
    "MarkovTraceModel",
    "default_hsdpa_dir",
    "fit_markov_model",
    "heldout_traces",
    "hsdpa_heldout",
    "hsdpa_missing_message",
    "hsdpa_split",
    "is_trace_file",
    "load_model",
    "load_trace",
    "load_trace_dir",
    "save_model",
    "save_trace",
    "training_mixture",
    "training_traces",
]
