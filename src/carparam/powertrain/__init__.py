"""Powertrain physics shared by the stages: the workbook's traction curve."""
