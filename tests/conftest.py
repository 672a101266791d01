"""Session-wide test settings."""

import torch

# as the `softarm` command does by default: the batched kernels are small, and extra intra-op threads only
# contend with the FE worker processes on a 2-core machine
torch.set_num_threads(1)
