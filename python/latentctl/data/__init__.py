"""Dataset generation and loading (docs/design-learning.md#dataset)."""

from latentctl.data.config import PRESETS, GenerationConfig, make_config
from latentctl.data.dataset import Dataset
from latentctl.layout import layout_slices, x_layout
from latentctl.data.generate import generate
from latentctl.data.summary import format_summary, summarise

__all__ = ["PRESETS", "Dataset", "GenerationConfig", "format_summary", "generate", "make_config", "summarise",
           "x_layout", "layout_slices"]
