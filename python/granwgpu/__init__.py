"""granwgpu from Python: DSMC of dilute granular gases on the same Rust engines
as the ``granwgpu`` command line (no second implementation).

>>> import granwgpu
>>> scene = granwgpu.Scene.load("scenes/homogeneous.toml")
>>> scene.set("run.trajectories", 16)
>>> results = granwgpu.run(scene)
>>> results.observables["a2"]          # (mean, standard error)
>>> results.timeseries["a2"]           # numpy array, one value per sample

Errors carry the command line's message: a bad scene raises ``ValueError``,
anything else that stops a run (no GPU adapter, a folder in use, a diverged
run) ``RuntimeError``. Ctrl-C during ``run`` stops between chunks, keeps what
was sampled and raises :class:`Interrupted` (a ``KeyboardInterrupt``) whose
``results`` hold it.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Tuple, Union

import numpy as np

from . import _granwgpu, theory
from ._granwgpu import Scene as _Scene

__all__ = [
    "Scene",
    "Results",
    "Simulation",
    "Interrupted",
    "run",
    "merge",
    "devices",
    "theory",
    "__version__",
]

__version__: str = _granwgpu.__version__

PathLike = Union[str, "os.PathLike[str]"]


def _toml_value(value: Any) -> str:
    """A Python value as a TOML value (the text after ``--set key=``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return repr(value.item() if isinstance(value, np.generic) else value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) as a TOML value")


class Scene:
    """What to simulate: a versioned TOML scene (docs/running.md lists every
    field and its default), with overrides set by dotted keys as the command
    line's ``--set``."""

    def __init__(self, inner: _Scene) -> None:
        self._inner = inner

    @staticmethod
    def load(path: PathLike) -> "Scene":
        """Reads a scene file; a malformed one raises ``ValueError``."""
        return Scene(_Scene.load(os.fspath(path)))

    @staticmethod
    def from_toml(text: str) -> "Scene":
        """Parses scene text; a malformed one raises ``ValueError``."""
        return Scene(_Scene.from_toml(text))

    def set(self, key: str, value: Any) -> "Scene":
        """Sets ``key`` (dotted, e.g. ``"run.trajectories"``) to ``value`` (a
        number, bool, string, list or dict), as ``--set key=value``; returns
        the scene. An unknown key or a wrong type raises ``ValueError``."""
        self._inner.set_toml(key, _toml_value(value))
        return self

    def to_toml(self) -> str:
        """The scene with its overrides applied, as TOML."""
        return self._inner.to_toml()

    def check(self) -> List[str]:
        """Resolves the scene as a run would; returns its warnings. A scene
        that cannot run (an impossible parameter, a time step or cell that
        breaks the method) raises ``ValueError``."""
        return self._inner.check()

    def setup(self) -> Dict[str, Any]:
        """The resolved setup (what the engines run), as a dict."""
        return json.loads(self._inner.setup_json())

    @property
    def name(self) -> Optional[str]:
        return self._inner.name

    def __repr__(self) -> str:
        return repr(self._inner)


def _scene(scene: Union[Scene, PathLike]) -> Scene:
    return scene if isinstance(scene, Scene) else Scene.load(scene)


def _read_csv(path: Path) -> Dict[str, np.ndarray]:
    """A CSV file as {column: numpy array} (numbers as floats, others as str)."""
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    out: Dict[str, np.ndarray] = {}
    for k, name in enumerate(header):
        column = [r[k] for r in body]
        try:
            out[name] = np.array([float(x) for x in column])
        except ValueError:
            out[name] = np.array(column)
    return out


class Results:
    """What a run measured, read from its run folder (the files the command
    line writes: summary.json, timeseries.csv, profiles.csv, grid.csv).

    - ``observables``: name → (mean, standard error)
    - ``setup``: the resolved setup (dict)
    - ``modes``: the layered modes, a dict of numpy arrays (k, power, error …)
    - ``grid_modes``: a box's mode powers and growth rates, likewise
    - ``species``: a mixture's per-species results (T_k/T, a2_k, ζ_k*, ν_k*
      beside the Maxwellian theory), a dict of arrays (empty for one component)
    - ``timeseries``, ``profiles``, ``grid``, ``composition`` (a layered
      mixture's fractions per layer), ``velocity_pdf`` (with
      ``observe.velocity_pdf``: per axis and bin the marginal's density, its
      error and the Gaussian, linear Grad and Gram–Charlier curves): the CSV
      tables as dicts of arrays
    - ``summary``: the whole summary.json
    - ``interrupted``: whether the run was stopped before its end
    """

    def __init__(self, folder: PathLike) -> None:
        folder = Path(folder)
        summary_path = folder / "summary.json"
        if not summary_path.exists():
            raise ValueError(f"{folder} holds no finished run (no summary.json): run a scene there first")
        self.folder = folder
        self.summary: Dict[str, Any] = json.loads(summary_path.read_text())
        results = self.summary["results"]
        self.observables: Dict[str, Tuple[float, float]] = {
            k: (v["mean"], v["stderr"]) for k, v in results["observables"].items()
        }
        self.setup: Dict[str, Any] = self.summary["setup"]
        self.interrupted: bool = bool(self.summary.get("interrupted", False))
        self.modes = self._table(results.get("modes", []))
        self.grid_modes = self._table(results.get("grid_modes", []))
        # The partners' rates stay in summary["results"]["species"][k]["partners"].
        self.species = self._table(
            [{k: v for k, v in r.items() if k != "partners"} for r in results.get("species", [])]
        )
        self.timeseries = _read_csv(folder / "timeseries.csv")
        self.profiles = _read_csv(folder / "profiles.csv")
        self.grid = _read_csv(folder / "grid.csv")
        self.composition = _read_csv(folder / "composition.csv")
        self.velocity_pdf = _read_csv(folder / "velocity_pdf.csv")

    @staticmethod
    def _table(rows: List[Dict[str, Any]]) -> Dict[str, np.ndarray]:
        """A list of records as {field: array}; an estimate {mean, stderr}
        becomes two columns, ``field`` and ``field_stderr``."""
        out: Dict[str, list] = {}
        for r in rows:
            for k, v in r.items():
                if isinstance(v, dict) and "mean" in v:
                    out.setdefault(k, []).append(v["mean"])
                    out.setdefault(k + "_stderr", []).append(v["stderr"])
                else:
                    out.setdefault(k, []).append(np.nan if v is None else v)
        return {k: np.array(v) for k, v in out.items()}

    @classmethod
    def load(cls, folder: PathLike) -> "Results":
        """The results of a finished (or interrupted) run folder."""
        return cls(folder)

    def to_pandas(self) -> Dict[str, Any]:
        """The tables as pandas DataFrames (needs pandas): "observables"
        (index: name; columns mean, stderr) and each non-empty one of
        "timeseries", "profiles", "grid", "composition", "velocity_pdf", "modes",
        "grid_modes", "species"."""
        import pandas as pd

        out: Dict[str, Any] = {
            "observables": pd.DataFrame.from_dict(self.observables, orient="index", columns=["mean", "stderr"])
        }
        for name in ["timeseries", "profiles", "grid", "composition", "velocity_pdf", "modes", "grid_modes", "species"]:
            table = getattr(self, name)
            if table:
                out[name] = pd.DataFrame(table)
        return out

    def __repr__(self) -> str:
        return f"Results({self.folder}, {len(self.observables)} observables)"


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run between chunks; ``results`` holds what was sampled
    and, when the run was given ``out``, that folder a checkpoint to
    continue from (``Simulation.resume(out)``; a temporary folder is removed)."""

    def __init__(self, results: Results) -> None:
        super().__init__("run interrupted; what was sampled is in .results")
        self.results = results


def run(
    scene: Union[Scene, PathLike],
    backend: str = "cpu",
    out: Optional[PathLike] = None,
    progress: bool = True,
    adapter: Optional[str] = None,
) -> Results:
    """Runs a scene to its end and returns its results: the command line's
    ``granwgpu run SCENE --backend BACKEND --out OUT``, whose files ``out``
    then holds (a temporary folder, removed, when ``out`` is None).

    ``backend``: "cpu", "vulkan", "gl", "metal", "dx12" or "auto";
    ``adapter``: part of a GPU adapter's name (see :func:`devices`).
    """
    s = _scene(scene)
    if out is not None:
        return _run_into(s, Path(out), backend, progress, adapter)
    with tempfile.TemporaryDirectory(prefix="granwgpu-") as tmp:
        return _run_into(s, Path(tmp) / "run", backend, progress, adapter)


def _run_into(s: Scene, out: Path, backend: str, progress: bool, adapter: Optional[str]) -> Results:
    interrupted = _granwgpu.run_folder(s._inner, os.fspath(out), backend, adapter, progress)
    results = Results(out)
    if interrupted:
        raise Interrupted(results)
    return results


class Simulation:
    """A scene on an engine, advanced sample by sample (HOOMD-blue style):

    >>> sim = granwgpu.Simulation(scene)
    >>> while not sim.finished:
    ...     sim.advance(10)
    ...     print(sim.latest()["a2"])
    >>> sim.results().observables
    """

    def __init__(self, scene: Union[Scene, PathLike], backend: str = "cpu", adapter: Optional[str] = None) -> None:
        self._inner = _granwgpu.Simulation(_scene(scene)._inner, backend, adapter)

    @classmethod
    def resume(cls, folder: PathLike, backend: str = "cpu", adapter: Optional[str] = None) -> "Simulation":
        """Continues the run checkpointed in ``folder``."""
        sim = cls.__new__(cls)
        sim._inner = _granwgpu.Simulation.resume(os.fspath(folder), backend, adapter)
        return sim

    def advance(self, samples: int = 1) -> "Simulation":
        """Advances by ``samples`` samples (fewer at the end of the run)."""
        self._inner.advance(samples)
        return self

    @property
    def finished(self) -> bool:
        return self._inner.finished

    @property
    def step(self) -> int:
        return self._inner.step

    def latest(self) -> Optional[Dict[str, Any]]:
        """The last sample's ensemble values (estimates as (mean, stderr))."""
        return self._inner.latest()

    def particles(self) -> Dict[str, np.ndarray]:
        """Copies of the particles: "velocities" (trajectories, N, d), d = 3
        for spheres and 2 for disks,
        "positions" (trajectories, N, d) for domains that store them,
        "spins" (trajectories, N, 3) for rough spheres."""
        return self._inner.particles()

    def checkpoint(self, folder: PathLike) -> None:
        """Saves the run into ``folder``, for :meth:`Simulation.resume`."""
        self._inner.checkpoint(os.fspath(folder))

    def results(self, out: Optional[PathLike] = None) -> Results:
        """The results of what was sampled so far (written into ``out``, or
        read through a temporary folder)."""
        if out is not None:
            self._inner.write_report(os.fspath(out))
            return Results(out)
        with tempfile.TemporaryDirectory(prefix="granwgpu-") as tmp:
            self._inner.write_report(tmp)
            return Results(tmp)


def merge(out: PathLike, shards: Iterable[PathLike]) -> Results:
    """Merges finished shard folders into the run folder ``out`` (bitwise the
    run done unsharded): the command line's ``merge``."""
    _granwgpu.merge(os.fspath(out), [os.fspath(s) for s in shards])
    return Results(out)


def devices() -> List[str]:
    """The GPU adapters wgpu finds (empty without any; the CPU engine always works)."""
    return _granwgpu.devices()
