"""The repeatability report: figures like the seed paper's, a paper comparison, HTML and
Markdown pages and the summary.json of issue 6."""
from .figures import all_figures
from .paper import CONFIGS, TABLE1_MOVES_PX, TABLE1_STD_PX, PaperConfig, closest_config
from .text import GrayNoiseSection, comparison_table, findings, summary_lines, write_html, write_markdown

__all__ = ["all_figures", "GrayNoiseSection", "CONFIGS", "TABLE1_MOVES_PX", "TABLE1_STD_PX", "PaperConfig",
           "closest_config", "comparison_table", "findings", "summary_lines", "write_html", "write_markdown"]
