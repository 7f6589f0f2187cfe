"""The one base of every scenario, sweep, tuning and runtime model: frozen, no unknown keys, no NaN.

Models are usable as dictionary keys and in sets whatever their fields hold (lists, mappings of
parameters): the hash is that of the canonical JSON of the model, so two equal models hash alike --
the caches of the engine (one desired motion per distinct reference and formation) rely on it.
"""

from __future__ import annotations

import json

from pydantic import BaseModel, ConfigDict


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)

    def __hash__(self) -> int:
        return hash((type(self).__qualname__, json.dumps(self.model_dump(mode="json"), sort_keys=True)))
