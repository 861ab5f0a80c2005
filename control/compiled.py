"""Compiled evaluation: the model's control surface precomputed on a grid, interpolated.

For each output the grid holds the two integrals of the aggregated output membership,
its area D and its moment N (centroid = N / D). Both vary continuously with the inputs even
where rules start or stop firing, whereas the centroid jumps there (a rule firing at 1e-6
already moves the centroid to its term); interpolating N and D and dividing keeps those
edges exact. The grid nodes are the inputs' own universe samples, at which scikit-fuzzy
samples the membership functions: between nodes every membership is linear, so the set of
firing rules is constant inside a cell and D interpolates to zero exactly where no rule
fires, where the output takes its default.

Per evaluation: a few float operations per output in plain Python (no numpy call overhead).
"""

from __future__ import annotations

import time

import numpy as np

from beesight.config.errors import ConfigError
from beesight.control.model import FuzzyModel, Variable
from beesight.control.outputs import resolve_outputs
from beesight.control.types import FuzzyOutput

_OUTPUT_OVERSAMPLING = 8
_CHUNK_NODES = 1024  # bounds the temporary arrays (memory on small boards)
_EMPTY_AREA = 1e-12


def _memberships(var: Variable, x: np.ndarray) -> dict[str, np.ndarray]:
    """Each term's membership at ``x``, interpolated from the sampled universe (as skfuzzy)."""
    u = var.samples()
    return {t.name: np.interp(x, u, t.membership(u)) for t in var.terms}


def _rule_strengths(model: FuzzyModel, mu: dict[str, dict[str, np.ndarray]]) -> list[np.ndarray]:
    strengths = []
    for rule in model.rules:
        s = None
        for group in rule.any_of:
            g = None
            for c in group:
                m = mu[c.variable][c.term]
                m = 1.0 - m if c.negated else m
                g = m if g is None else np.minimum(g, m)
            s = g if s is None else np.maximum(s, g)
        strengths.append(s)
    return strengths


def _area_and_moment(var: Variable, cuts: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(nodes,) area and moment of max_t min(cut_t, mu_t(y)) over the output universe."""
    u = var.samples()
    y = np.linspace(u[0], u[-1], (len(u) - 1) * _OUTPUT_OVERSAMPLING + 1)
    mfs = {t.name: np.interp(y, u, t.membership(u)) for t in var.terms}
    n_nodes = len(next(iter(cuts.values())))
    area = np.empty(n_nodes)
    moment = np.empty(n_nodes)
    dy = y[1] - y[0]
    for start in range(0, n_nodes, _CHUNK_NODES):
        sl = slice(start, start + _CHUNK_NODES)
        agg = np.zeros((len(range(n_nodes)[sl]), len(y)))
        for name, mf in mfs.items():
            np.maximum(agg, np.minimum(cuts[name][sl, None], mf[None, :]), out=agg)
        area[sl] = dy * (agg.sum(axis=1) - 0.5 * (agg[:, 0] + agg[:, -1]))
        ay = agg * y
        moment[sl] = dy * (ay.sum(axis=1) - 0.5 * (ay[:, 0] + ay[:, -1]))
    return area, moment


def _refined(samples: np.ndarray, refine: int) -> np.ndarray:
    """The universe samples with ``refine - 1`` nodes added inside each step."""
    if refine <= 1:
        return samples
    return np.linspace(samples[0], samples[-1], (len(samples) - 1) * refine + 1)


class CompiledModel:
    """A model compiled to interpolation tables; ``evaluate(values)`` as :class:`ExactModel`."""

    def __init__(
        self,
        model: FuzzyModel,
        cruise_speed: float,
        refine: int | None = None,
        max_nodes: int = 50_000,
    ) -> None:
        """``refine``: nodes per universe step (default: as many as ``max_nodes`` allows,
        at most 4); finer grids shrink the interpolation error at the firing edges."""
        if len(model.inputs) not in (1, 2):
            raise ConfigError(
                f"compiled evaluation supports 1 or 2 inputs; this model has "
                f'{len(model.inputs)}: use evaluation = "exact"',
                key="inputs",
                source=model.source,
            )
        t0 = time.perf_counter()
        self.model = model
        self.cruise_speed = cruise_speed
        if refine is None:
            base = int(np.prod([len(var.samples()) for var in model.inputs]))
            refine = int(max(1, min(4, (max_nodes / base) ** (1 / len(model.inputs)))))
        self.refine = refine
        axes = [_refined(var.samples(), refine) for var in model.inputs]
        grids = np.meshgrid(*axes, indexing="ij")
        nodes = [g.ravel() for g in grids]
        mu = {var.name: _memberships(var, x) for var, x in zip(model.inputs, nodes, strict=True)}
        strengths = _rule_strengths(model, mu)
        self._tables: dict[str, tuple[list[float], list[float]]] = {}
        for out in model.outputs:
            cuts = {t.name: np.zeros(len(nodes[0])) for t in out.terms}
            for rule, s in zip(model.rules, strengths, strict=True):
                for o, term in rule.then:
                    if o == out.name:
                        np.maximum(cuts[term], s, out=cuts[term])
            area, moment = _area_and_moment(out, cuts)
            self._tables[out.name] = (area.tolist(), moment.tolist())
        self._lo = [float(a[0]) for a in axes]
        self._hi = [float(a[-1]) for a in axes]
        self._n = [len(a) for a in axes]
        self._step = [
            (h - lo) / (n - 1) for lo, h, n in zip(self._lo, self._hi, self._n, strict=True)
        ]
        self._outputs = tuple(out.name for out in model.outputs)
        self.compile_time_s = time.perf_counter() - t0
        self.node_count = len(nodes[0])

    # ------------------------------------------------------------------ disk cache
    def tables(self) -> dict[str, np.ndarray]:
        """The compiled state as arrays (for :meth:`restore`)."""
        out = {
            "lo": np.array(self._lo),
            "hi": np.array(self._hi),
            "n": np.array(self._n),
            "refine": np.array([self.refine]),
        }
        for name, (area, moment) in self._tables.items():
            out[f"area_{name}"] = np.array(area)
            out[f"moment_{name}"] = np.array(moment)
        return out

    @classmethod
    def restore(
        cls, model: FuzzyModel, cruise_speed: float, tables: dict[str, np.ndarray]
    ) -> CompiledModel:
        """A compiled model from :meth:`tables` of the same model, without compiling."""
        self = cls.__new__(cls)
        self.model = model
        self.cruise_speed = cruise_speed
        self.refine = int(tables["refine"][0])
        self._lo = [float(v) for v in tables["lo"]]
        self._hi = [float(v) for v in tables["hi"]]
        self._n = [int(v) for v in tables["n"]]
        self._step = [
            (h - lo) / (n - 1) for lo, h, n in zip(self._lo, self._hi, self._n, strict=True)
        ]
        self._outputs = tuple(out.name for out in model.outputs)
        self._tables = {
            name: (tables[f"area_{name}"].tolist(), tables[f"moment_{name}"].tolist())
            for name in self._outputs
        }
        self.compile_time_s = 0.0
        self.node_count = int(np.prod(self._n))
        return self

    def _cell(self, axis: int, value: float) -> tuple[int, float]:
        lo, hi, n, step = self._lo[axis], self._hi[axis], self._n[axis], self._step[axis]
        x = lo if value < lo else hi if value > hi else value
        i = int((x - lo) / step)
        if i > n - 2:
            i = n - 2
        return i, (x - lo) / step - i

    def raw(self, values: tuple[float, ...]) -> dict[str, float | None]:
        out: dict[str, float | None] = {}
        if len(self._n) == 1:
            i, t = self._cell(0, values[0])
            for name in self._outputs:
                area, moment = self._tables[name]
                d = area[i] + t * (area[i + 1] - area[i])
                m = moment[i] + t * (moment[i + 1] - moment[i])
                out[name] = m / d if d > _EMPTY_AREA else None
            return out
        i, tx = self._cell(0, values[0])
        j, ty = self._cell(1, values[1])
        ny = self._n[1]
        k00 = i * ny + j
        k10 = k00 + ny
        w00, w01 = (1 - tx) * (1 - ty), (1 - tx) * ty
        w10, w11 = tx * (1 - ty), tx * ty
        for name in self._outputs:
            a, m = self._tables[name]
            d = w00 * a[k00] + w01 * a[k00 + 1] + w10 * a[k10] + w11 * a[k10 + 1]
            n = w00 * m[k00] + w01 * m[k00 + 1] + w10 * m[k10] + w11 * m[k10 + 1]
            out[name] = n / d if d > _EMPTY_AREA else None
        return out

    def evaluate(self, values: tuple[float, ...]) -> FuzzyOutput:
        return resolve_outputs(self.model, self.raw(values), self.cruise_speed)

    def evaluate_many(self, values: np.ndarray) -> dict[str, np.ndarray]:
        result = {name: np.empty(len(values)) for name in self._outputs}
        for i, row in enumerate(values):
            for name, v in self.raw(tuple(row)).items():
                result[name][i] = np.nan if v is None else v
        return result
