"""A count shared by a dataset's copies in DataLoader worker processes."""
import torch


class WorkerCounter:
    """Events counted in DataLoader workers, read in the main process.

    A DataLoader works on copies of the dataset in its worker processes, so
    a plain attribute counted there never reaches the main process. The
    count lives in a small tensor in shared memory instead (inherited by
    forked workers, passed by handle to spawned ones); each process adds to
    its own slot (the main process to slot 0, worker ``i`` to slot ``1 + i``
    modulo the slots left), so no lock is needed.

    Args:
        slots (int): Slots of the tensor; workers beyond ``slots - 1``
            share slots. Defaults to 64.
    """

    def __init__(self, slots: int = 64) -> None:
        if slots < 2:
            raise ValueError(f'WorkerCounter needs at least 2 slots, got '
                             f'{slots}')
        self.counts = torch.zeros(slots, dtype=torch.int64).share_memory_()

    def add(self, value: int = 1) -> None:
        """Add ``value`` in this process's slot."""
        info = torch.utils.data.get_worker_info()
        slot = 0 if info is None else 1 + info.id % (len(self.counts) - 1)
        self.counts[slot] += value

    def total(self) -> int:
        """The sum over all processes."""
        return int(self.counts.sum())

    def pop(self) -> int:
        """The sum over all processes; the count restarts from zero.

        Call it while no worker is counting (at the end of an epoch).
        """
        value = self.total()
        self.counts.zero_()
        return value


__all__ = ['WorkerCounter']
