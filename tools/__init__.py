"""Tools of the project that measure nothing: they fetch data, render the documentation's tables
from results files, fit constants, and drive training stages. Run each as ``python -m tools.NAME``."""
