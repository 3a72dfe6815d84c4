"""The batch's result store: one JSON file per (recording content, analysis, options).

Layout under the output directory::

    results/<sha256[:16]>/<analysis>-<options_key>.json     the task's record (status, result)
    results/<sha256[:16]>/<analysis>-<options_key>/         its files (the report's page, figures)

Content-addressed: a renamed or moved recording is still recognised as finished. A record is
written after its files, through a temporary name and a rename, so a record that exists is
complete (a batch stopped mid-write leaves no half record behind).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["ResultStore"]


class ResultStore:
    """Records of finished (and failed) tasks under ``root/results``."""

    def __init__(self, root):
        self.root = Path(root)
        self.dir = self.root / "results"

    def _base(self, sha256: str, analysis: str, options_key: str) -> Path:
        return self.dir / sha256[:16] / f"{analysis}-{options_key}"

    def record_path(self, sha256: str, analysis: str, options_key: str) -> Path:
        return self._base(sha256, analysis, options_key).with_suffix(".json")

    def files_dir(self, sha256: str, analysis: str, options_key: str) -> Path:
        return self._base(sha256, analysis, options_key)

    def get(self, sha256: str, analysis: str, options_key: str) -> dict | None:
        """The stored record, or None when there is none (or it cannot be read)."""
        p = self.record_path(sha256, analysis, options_key)
        try:
            return json.loads(p.read_text())
        except (OSError, ValueError):
            return None

    def finished(self, sha256: str, analysis: str, options_key: str) -> dict | None:
        """The stored record when it is a finished result of exactly this content and options."""
        rec = self.get(sha256, analysis, options_key)
        if rec and rec.get("status") == "done" and rec.get("sha256") == sha256 \
                and rec.get("options_key") == options_key:
            return rec
        return None

    def put(self, rec: dict) -> Path:
        """Write a task's record (and its ``files``, which are not kept in the JSON)."""
        from ..cli import _clean

        sha, name, key = rec["sha256"], rec["analysis"], rec["options_key"]
        files = rec.pop("files", None) or {}
        if files:
            d = self.files_dir(sha, name, key)
            d.mkdir(parents=True, exist_ok=True)
            for fname, data in files.items():
                (d / Path(fname).name).write_bytes(data)
            rec["files"] = sorted(files)
        p = self.record_path(sha, name, key)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(p.name + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(_clean(rec), indent=1, sort_keys=True) + "\n")
        os.replace(tmp, p)
        return p
