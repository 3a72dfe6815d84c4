"""vps_analysis: the offline tool (MCAP I/O, statistics, the paper's experiments, gap
diagnosis, reports). Imports no rclpy: runs on a laptop with pip-installed numpy,
OpenCV and mcap only. CLI: ``vps_analysis SUBCOMMAND`` or ``python -m vps_analysis``."""

__all__: list[str] = []
