"""Reading a recording's series: progress, the topic asked for, and what to say when the
asked-for source is missing (issue 11, items 6 and 10)."""
import json

import numpy as np
from analysis_samples import write_discs

from vps_analysis.cli import main


def test_centroids_topic_shows_progress_when_asked(tmp_path, capsys):
    from vps_analysis.series import series_from_recording
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((30, 2)), centroids=True, images=False)
    fs = series_from_recording(p, progress=True)
    assert fs.n_frames == 30 and "centroids" in capsys.readouterr().err        # a tqdm bar on stderr
    series_from_recording(p, progress=False)
    assert capsys.readouterr().err == ""


def test_image_topic_that_does_not_exist_is_an_error(tmp_path, capsys):
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((12, 2)), centroids=True, images=True)
    assert main(["repeatability", str(p), "--image-topic", "/nope"]) == 2
    assert "has no topic '/nope'" in capsys.readouterr().err


def test_source_images_without_images_says_what_there_is(tmp_path, capsys):
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((12, 2)), centroids=True, images=False)
    assert main(["repeatability", str(p), "--source", "images"]) == 2
    err = capsys.readouterr().err
    assert "no sensor_msgs/msg/Image topic to re-extract from, but it has the 'centroids' topic" in err
    assert "--source centroids" in err
    assert main(["repeatability", str(p), "--json", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["source"].startswith("centroids topic")
