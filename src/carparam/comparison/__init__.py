"""The simplified model against the full vehicle: the reference manoeuvres and the driven lap."""
