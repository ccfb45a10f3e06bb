"""Run bookkeeping: artefact store, commit of the outputs, retention, run diff, report, links."""
