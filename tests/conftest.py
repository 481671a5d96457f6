"""Shared test setup: one torch thread, so results and run time do not depend
on the machine's core count (the CI and dev boxes have two cores)."""
import torch

torch.set_num_threads(1)
