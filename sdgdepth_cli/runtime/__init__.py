"""The process: which device and how many CPU threads it computes with, its precision, the
``torchrun`` environment, worker pools that end with their command, the return of freed heap."""
