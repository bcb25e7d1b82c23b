"""The motion data sets this project knows: where their files are, how to read them, splits.

Splits are fixed and by clip: Human3.6M S11 is held out (S5, the literature's test subject,
is not distributed here); CMU keeps its own ``test/`` folder; Bandai-Namco holds out the
clips whose name hashes to 0 mod 10 (sha1 of the file name without extensions), about 10%.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vidforecast.core.errors import InputError
from vidforecast.core.motion import SmplMotion
from vidforecast.datasets import joint_maps
from vidforecast.datasets.retarget import JointMap
from vidforecast.datasets.source import SourceMotion, stem_without_xz


def _bandai_split(path: Path) -> str:
    digest = hashlib.sha1(stem_without_xz(path).encode()).digest()
    return "test" if digest[0] % 10 == 0 else "train"


def _h36m_split(path: Path) -> str:
    return "test" if path.parent.name == "S11" else "train"


def _cmu_split(path: Path) -> str:
    return "test" if "test" in path.parts[-3:-1] else "train"


def _read_h36m(path: Path) -> SourceMotion:
    from vidforecast.datasets.expmap import read_h36m_expmap

    return read_h36m_expmap(path)


def _read_cmu_expmap(path: Path) -> SourceMotion:
    from vidforecast.datasets.expmap import read_cmu_expmap

    return read_cmu_expmap(path)


def _read_bvh(path: Path) -> SourceMotion:
    from vidforecast.datasets.bvh import read_bvh

    return read_bvh(path)


def _read_amc(path: Path) -> SourceMotion:
    from vidforecast.datasets.asfamc import read_amc

    subject = stem_without_xz(path).split("_")[0]
    candidates = [path.with_name(f"{subject}.asf"), path.with_name(f"{subject}.asf.xz")]
    asf = next((c for c in candidates if c.exists()), None)
    if asf is None:
        raise InputError(path, f"has no skeleton file beside it (looked for {subject}.asf and {subject}.asf.xz)")
    return read_amc(path, asf)


def _read_amass(path: Path) -> SmplMotion:
    from vidforecast.datasets.amass import read_amass

    return read_amass(path)


@dataclass(frozen=True)
class DatasetSpec:
    """One data set: its folder under the data root, file patterns, reader, joint map, licence."""

    name: str
    folder: str
    patterns: tuple[str, ...]
    read: Callable[[Path], SourceMotion | SmplMotion]
    joint_map: Callable[[SourceMotion], JointMap] | None  # None: the reader already gives SMPL
    split_of: Callable[[Path], str]
    licence: str
    in_cache: bool = True  # False for a check-only copy of data another set already holds

    def files(self, data_root: Path) -> list[Path]:
        """The data set's files under ``data_root`` (the shared data folder or this set's own folder)."""
        base = data_root if data_root.as_posix().rstrip("/").endswith(self.folder) else data_root / self.folder
        return sorted({p for pat in self.patterns for p in base.glob(pat) if p.is_file()})


DATASETS: tuple[DatasetSpec, ...] = (
    DatasetSpec(
        "h36m",
        "h36m",
        ("S*/*.txt", "S*/*.txt.xz"),
        _read_h36m,
        lambda m: joint_maps.H36M,
        _h36m_split,
        "Human3.6M licence: academic, non-commercial",
    ),
    DatasetSpec(
        "bandai_namco",
        "bandai_namco",
        ("dataset-*/*.bvh", "dataset-*/*.bvh.xz"),
        _read_bvh,
        lambda m: joint_maps.BANDAI_NAMCO,
        _bandai_split,
        "CC BY-NC 4.0 (Bandai Namco Research Motion)",
    ),
    DatasetSpec(
        "cmu_expmap",
        "cmu/expmap",
        ("*/*/*.txt", "*/*/*.txt.xz"),
        _read_cmu_expmap,
        lambda m: joint_maps.CMU38,
        _cmu_split,
        "CMU Graphics Lab mocap terms (free for research, may be included in products)",
    ),
    DatasetSpec(
        "cmu_asfamc",
        "cmu/asfamc",
        ("*.amc", "*.amc.xz"),
        _read_amc,
        lambda m: joint_maps.CMU_ASF,
        lambda p: "train",
        "CMU Graphics Lab mocap terms",
    ),
    DatasetSpec(
        "amass",
        "amass",
        ("**/*.npz", "**/*.npz.xz"),
        _read_amass,
        None,
        lambda p: "test" if "test" in p.parts else "train",
        "AMASS licence: academic, non-commercial (per sub-set)",
    ),
    DatasetSpec(
        "cmu_bvh",
        "cmu/asfamc",
        ("*.bvh", "*.bvh.xz"),
        _read_bvh,
        lambda m: joint_maps.CMU_BVH,
        lambda p: "train",
        "CMU Graphics Lab mocap terms",
        in_cache=False,
    ),
)


def dataset_by_name(name: str) -> DatasetSpec:
    for spec in DATASETS:
        if spec.name == name:
            return spec
    raise KeyError(name)


def spec_for_file(path: Path) -> DatasetSpec:
    """The data set a single motion file belongs to, from its extension and, for text, its columns."""
    from vidforecast.datasets.source import open_text

    name = path.name.lower().removesuffix(".xz")
    if name.endswith(".npz"):
        return dataset_by_name("amass")
    if name.endswith(".amc"):
        return dataset_by_name("cmu_asfamc")
    if name.endswith(".bvh"):
        text = open_text(path)
        return dataset_by_name("bandai_namco" if "UpperLeg_L" in text[:5000] else "cmu_bvh")
    if name.endswith(".txt"):
        first = open_text(path).split("\n", 1)[0]
        return dataset_by_name("h36m" if len(first.split(",")) == 99 else "cmu_expmap")
    raise InputError(path, "is not a motion file this tool reads (.bvh, .txt exp-map, .amc, .npz, optionally .xz)")
