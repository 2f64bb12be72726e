"""PyTorch reference of the SMoDP model: the same config, tensors, forward, losses and
formats as the C++ side (docs/model.md), used as a parity oracle and for multi-GPU training."""
