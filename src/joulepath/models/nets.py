"""The paper's Conv1D network (section III-B) as a PyTorch module, shared by training and checkpoint loading.

Layer for layer (see `joulepath.models.conv1d` for the inputs and the normalisation)::

    (n, c, 32) ─ Conv1d k2 'same' ─ ReLU ─ Conv1d k2 'same' ─ ReLU ─ MaxPool 2 ─►  (n, w1, 16)
               ─ Conv1d k3 valid  ─ ReLU ─ Conv1d k3 valid  ─ ReLU ─ MaxPool 2 ─►  (n, w2,  6)
               ─ Conv1d k3 valid  ─ ReLU ─ Conv1d k3 valid  ─ ReLU ─ MaxPool 2 ─►  (n, w3,  1)
               ─ flatten (n, w3) [─ concat extra (n, k)] ─ FC ``fc_units`` ReLU ─ FC n_out ─► (n, n_out)
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

# padding='same' with the paper's even kernel (2) makes PyTorch copy a zero-padded input; that is intended.
warnings.filterwarnings("ignore", message="Using padding='same' with even kernel", category=UserWarning)


def build_net(widths: tuple[int, int, int], fc_units: int, n_extra: int, in_channels: int,
              n_out: int = 2) -> torch.nn.Module:
    """A freshly initialised Conv1D network (weights drawn from torch's current RNG state).

    Parameters
    ----------
    widths : (3,) int
        Channels of the three convolution stacks.
    fc_units : int
        Units of the hidden fully connected layer.
    n_extra : int
        Extra inputs concatenated to the flattened convolution output (2 for ``conv1d+``, else 0).
    in_channels : int
        Input channels: the wheel-trace grid's columns (8).
    n_out : int
        Outputs: 2 (E_c, E_r); 5 for a heteroscedastic head (the means of E_c, E_r and the log-variances of
        E_c, E_r and the net energy, `joulepath.models.ensemble.HeteroscedasticConv1D`).

    Returns
    -------
    torch.nn.Module
        ``forward(x (n, in_channels, 32) float32, extra (n, n_extra) float32 or None) -> (n, n_out)``, on
        standardised inputs and targets.
    """
    import torch
    from torch import nn

    class Conv1DNet(nn.Module):
        """The paper's Conv1D network on standardised inputs: ``forward(x (n, 8, 32), extra (n, k)) -> (n, 2)``."""

        def __init__(self) -> None:
            super().__init__()
            w1, w2, w3 = widths
            self.stack1 = nn.Sequential(
                nn.Conv1d(in_channels, w1, 2, padding="same"), nn.ReLU(),
                nn.Conv1d(w1, w1, 2, padding="same"), nn.ReLU(), nn.MaxPool1d(2),
            )
            self.stack2 = nn.Sequential(
                nn.Conv1d(w1, w2, 3), nn.ReLU(), nn.Conv1d(w2, w2, 3), nn.ReLU(), nn.MaxPool1d(2),
            )
            self.stack3 = nn.Sequential(
                nn.Conv1d(w2, w3, 3), nn.ReLU(), nn.Conv1d(w3, w3, 3), nn.ReLU(), nn.MaxPool1d(2),
            )
            self.flatten = nn.Flatten()
            self.fc1 = nn.Linear(w3 + n_extra, fc_units)
            self.relu = nn.ReLU()
            self.fc2 = nn.Linear(fc_units, n_out)
            self.n_extra = n_extra

        def forward(self, x: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
            with warnings.catch_warnings():  # see the module-level filter; pytest resets global filters
                warnings.simplefilter("ignore", UserWarning)
                h = self.stack1(x)
            h = self.flatten(self.stack3(self.stack2(h)))
            if self.n_extra:
                h = torch.cat([h, extra], dim=1)
            return self.fc2(self.relu(self.fc1(h)))

    return Conv1DNet()
