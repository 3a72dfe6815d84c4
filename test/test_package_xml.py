"""package.xml names every runtime dependency: each module the nodes and the core import is
covered by an exec_depend, or is one of the pip-only libraries the README lists."""
import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: import name -> rosdep key (python3-* keys of the libraries)
ROSDEP = {"numpy": "python3-numpy", "cv2": "python3-opencv", "scipy": "python3-scipy",
          "matplotlib": "python3-matplotlib", "yaml": "python3-yaml", "statsmodels": "python3-statsmodels",
          "tqdm": "python3-tqdm"}
#: no rosdep key: pip, named in README.md
PIP_ONLY = {"mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "rosbags": "rosbags", "allantools": "allantools",
            "pyarrow": "pyarrow", "dask": "'dask[distributed]'", "distributed": "'dask[distributed]'",
            "fsspec": "fsspec", "psutil": "psutil", "numba": "numba", "threadpoolctl": "threadpoolctl",
            "isal": "isal", "zstandard": "zstandard", "lz4": "lz4"}
OWN = {"vps_centroid", "vps_analysis"}


def _imports():
    names = set()
    for path in list((ROOT / "vps_centroid").rglob("*.py")) + list((ROOT / "vps_analysis").rglob("*.py")) + [
            ROOT / "launch" / "vps.launch.py"]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - OWN


def test_every_runtime_import_is_an_exec_depend_or_a_documented_pip_package():
    deps = {e.text for e in ET.parse(ROOT / "package.xml").getroot().iter("exec_depend")}
    readme = (ROOT / "README.md").read_text()
    pip_line = " ".join(re.findall(r"`pip install ([^`]+)`", readme)).split()
    missing = []
    for name in sorted(_imports()):
        if name in ROSDEP:
            ok = ROSDEP[name] in deps
        elif name in PIP_ONLY:
            ok = PIP_ONLY[name] in pip_line
        else:                                    # a ROS package: its own rosdep key
            ok = name in deps
        if not ok:
            missing.append(name)
    assert missing == []
