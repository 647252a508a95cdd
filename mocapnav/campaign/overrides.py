"""``--set KEY=V1,V2,...``: config overrides, their cartesian product, each combination
validated by building the Config through the normal validated path (the YAML binding)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import yaml

from mocapnav.config import Config, parse_yaml
from mocapnav.errors import ConfigError
from mocapnav.yaml_binding import Builder


class _SetBuilder(Builder):
    """The config binding with ``--set KEY: ...`` as the place named in its errors."""

    def fail(self, path: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source} {path or '<top>'}: {message}")


@dataclass(frozen=True)
class OverrideSet:
    """One combination: dotted key -> value, in the order the ``--set`` options gave them."""

    values: tuple[tuple[str, Any], ...]

    def as_dict(self) -> dict[str, Any]:
        return dict(self.values)

    def nested(self) -> dict:
        """``{"controller.x.kp_per_s": 1.0}`` -> ``{"controller": {"x": {"kp_per_s": 1.0}}}``:
        what a config file with these keys would hold."""
        out: dict = {}
        for key, value in self.values:
            *parents, leaf = key.split(".")
            d = out
            for p in parents:
                d = d.setdefault(p, {})
            d[leaf] = value
        return out

    def label(self) -> str:
        return ", ".join(f"{k}={_shown(v)}" for k, v in self.values) or "(config as given)"

    def apply(self, base: Config) -> Config:
        """``base`` with these keys, validated (ConfigError naming ``--set KEY``)."""
        if not self.values:
            return base
        return _SetBuilder("--set").build(Config, self.nested(), base=base)

    def yaml_text(self) -> str:
        """A config file with these keys (``mocapnav fly --config`` over the same base)."""
        return yaml.safe_dump(self.nested(), sort_keys=False, default_flow_style=False)


def _shown(v: Any) -> str:
    return "null" if v is None else str(v).lower() if isinstance(v, bool) else str(v)


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets: ``1,[0.1,0.2],3`` -> three items."""
    items, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    items.append(cur)
    return items


_NON_FINITE = ("nan", "inf", "infinity")
"""Words that are floats in ``--set`` (strings in a config file)."""


def parse_value(text: str, key: str) -> Any:
    """One value as a config file would read it, by the same loader (:func:`parse_yaml`): numbers
    (``1e3`` too), true/false, null, strings, ``[a, b]`` lists; a date is a string, nesting is
    bounded, a key given twice is refused, errors name ``--set KEY``. The words ``nan`` and
    ``inf`` (strings in a file) are the floats here, which the binding refuses as not finite."""
    t = text.strip()
    if not t:
        raise ConfigError(f"--set {key}: expected a value, got nothing")
    if t.lower().lstrip("+-") in _NON_FINITE:   # unquoted: 'nan' in quotes stays a string
        return float(t)
    return parse_yaml(t, f"--set {key}")


def parse_sets(options: list[str], base: Config) -> tuple[OverrideSet, ...]:
    """The cartesian product of the ``--set`` options (in their order, the last varying
    fastest), each combination applied to ``base`` and validated; ``()`` without options.
    Raises ConfigError naming the key before anything flies."""
    axes: list[tuple[str, list[Any]]] = []
    for opt in options:
        key, eq, values = opt.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ConfigError(f"--set {opt}: expected KEY=VALUE[,VALUE...], e.g. "
                              f"controller.x.kp_per_s=1.0,1.5")
        if any(not part for part in key.split(".")):
            raise ConfigError(f"--set {key}: expected a dotted key such as "
                              f"controller.x.kp_per_s")
        if any(k == key for k, _ in axes):
            raise ConfigError(f"--set {key}: given twice (list its values in one --set)")
        parsed = [parse_value(v, key) for v in _split_top(values)]
        axes.append((key, parsed))
        for v in parsed:   # each value alone first: the error names the key and the value
            one = OverrideSet(((key, v),))
            sim = one.nested().get("sim")
            if isinstance(sim, dict) and "seed" in sim:
                # every run flies its own seed (--seeds, as fly --seed): a set of sim.seed
                # would fly the same seed under another label
                raise ConfigError(f"--set {key}: sim.seed is the campaign's --seeds (each run "
                                  f"flies its seed, as fly --seed); give the seeds there, "
                                  f"e.g. --seeds 0-63")
            one.apply(base)
    if not axes:
        return ()
    sets = tuple(OverrideSet(tuple(zip([k for k, _ in axes], combo)))
                 for combo in itertools.product(*[vs for _, vs in axes]))
    for s in sets:   # and every combination (cross-key rules)
        s.apply(base)
    return sets
