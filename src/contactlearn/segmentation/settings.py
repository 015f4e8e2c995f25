"""The parameter half of the scikit-learn estimator contract, without importing scikit-learn.

``get_params``, ``set_params`` and a repr of the non-default settings, as
``sklearn.base.BaseEstimator`` gives them (``sklearn.base.clone`` works on these segmenters).
Importing ``sklearn.base`` costs as much as the whole GaussianMixture, so the default
segmentation, which needs nothing else of scikit-learn, does not pay it.
"""

from __future__ import annotations

import inspect
from typing import Any


class Settings:
    """Mixin: an estimator whose ``__init__`` stores its keyword-only settings under their names."""

    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return sorted(p.name for p in signature.parameters.values() if p.kind is p.KEYWORD_ONLY)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The settings, by name (``deep`` is accepted for the contract; there are no sub-estimators)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> Settings:
        """Change settings by name; returns self."""
        known = self._param_names()
        for name, value in params.items():
            if name not in known:
                msg = f"{type(self).__name__}: unknown setting {name!r} (settings: {', '.join(known)})"
                raise ValueError(msg)
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        defaults = {
            p.name: p.default
            for p in inspect.signature(type(self).__init__).parameters.values()
            if p.kind is p.KEYWORD_ONLY
        }
        changed = [f"{k}={v!r}" for k, v in self.get_params().items() if not _same(v, defaults.get(k))]
        return f"{type(self).__name__}({', '.join(changed)})"


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return a is b
