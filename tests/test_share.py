"""deorbit_guidance.share: the ament index first, then the source checkout, then sys.prefix."""
from pathlib import Path

from deorbit_guidance import share
from deorbit_guidance.recording.golden import default_bags_dir
from sim_node.dispersions import default_spec_path

ROOT = Path(__file__).resolve().parents[1]


def _prefix(tmp_path, files=()):
    """An install prefix that the ament index lists deorbit_guidance in, holding `files`."""
    (tmp_path / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (tmp_path / "share/ament_index/resource_index/packages/deorbit_guidance").write_text("")
    for rel in files:
        f = tmp_path / "share/deorbit_guidance" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text("from the index\n")
    return tmp_path


def test_without_an_index_the_checkout_is_used(monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert share.source_checkout() == ROOT
    assert default_spec_path() == ROOT / "config" / "dispersions.yaml"
    assert default_bags_dir() == ROOT / "bags"
    assert default_bags_dir(write=True) == ROOT / "bags"


def test_the_ament_index_comes_first(monkeypatch, tmp_path):
    prefix = _prefix(tmp_path, ["config/dispersions.yaml", "bags/README.md"])
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert default_spec_path() == prefix / "share/deorbit_guidance/config/dispersions.yaml"
    assert default_bags_dir() == prefix / "share/deorbit_guidance/bags"
    assert default_bags_dir(write=True) == ROOT / "bags"      # never written into an install


def test_a_file_missing_from_the_index_falls_back(monkeypatch, tmp_path):
    prefix = _prefix(tmp_path, ["config/sim.yaml"])
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert share.share_path("config", "sim.yaml") == prefix / "share/deorbit_guidance/config/sim.yaml"
    assert default_spec_path() == ROOT / "config" / "dispersions.yaml"
    assert share.share_path("no", "such.file").parent == share.share_dirs()[-1] / "no"
