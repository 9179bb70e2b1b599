"""The fine-tuning optimisers by name (``finetune.optimizer``).

``OPTIMIZERS[name](learning_rate, weight_decay, decay_mask)`` is an optax transformation;
``decay_mask`` marks the leaves that ``adamw`` decays (the consequents: a decayed centre would
drift to the data mean).
"""

from __future__ import annotations

from collections.abc import Callable

import optax

OPTIMIZERS: dict[str, Callable[..., optax.GradientTransformation]] = {
    "adam": lambda learning_rate, weight_decay, decay_mask: optax.adam(learning_rate),
    "adamw": lambda learning_rate, weight_decay, decay_mask: optax.adamw(
        learning_rate, weight_decay=weight_decay, mask=decay_mask
    ),
    "sgd": lambda learning_rate, weight_decay, decay_mask: optax.sgd(learning_rate, momentum=0.9),
}
