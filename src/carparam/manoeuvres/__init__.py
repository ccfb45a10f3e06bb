"""The full vehicle's reference manoeuvres: the cases run on its FMU, their analyses, the runs and the plots."""
