"""Readers and writers of files: the car folder, vehicle XML, CSV, TOML, workbook and figures."""
