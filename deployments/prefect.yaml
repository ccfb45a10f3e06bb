# carparam deployments for a Prefect work pool: the recommended way for a team (docs/operations.md).
#
#   prefect work-pool create carparam --type process                 # once
#   prefect --no-prompt deploy --prefect-file deployments/prefect.yaml --all   # from the repository root
#   python -m deployments.worker --pool carparam --limit 1           # service: runs them (stops cleanly)
#   python -m deployments.watch                                      # service: emits the on-change events
#
# Without pull steps, `prefect deploy` records the folder it is run from (the repository root) as the
# runs' working folder; the flow resolves relative `car` / `out` against the project root in any case.
# Schedules live on the server: a nightly run that falls due while no worker is up stays Scheduled
# (shown Late) and runs when a worker polls again.
# For one process without a work pool, `make serve` (python -m deployments.serve) serves the same three
# deployments.

name: carparam
prefect-version: 3.9.4

definitions:
  parameters: &default_parameters
    car: data/cars/f3-ref
    out: out
    n_jobs: 2
  work_pool: &work_pool
    name: carparam
    work_queue_name: default

deployments:
  - name: full-car
    description: Derive the parameters of one car on demand (set `car` to its folder).
    entrypoint: flows/full_car.py:full_car
    tags: [carparam]
    parameters: *default_parameters
    work_pool: *work_pool

  - name: nightly
    description: Scheduled rerun of the reference car; cached stages cost nothing when nothing changed.
    entrypoint: flows/full_car.py:full_car
    tags: [carparam]
    parameters: *default_parameters
    work_pool: *work_pool
    schedules:  # one per car of deployments/serve.toml
      - slug: nightly-f3-ref
        cron: "0 2 * * *"
        timezone: UTC
        active: true
        parameters:
          car: data/cars/f3-ref
      - slug: nightly-f3-ref-hybrid
        cron: "0 2 * * *"
        timezone: UTC
        active: true
        parameters:
          car: data/cars/f3-ref-hybrid

  - name: on-change
    description: Started by the watcher's carparam.car.changed event, with the changed car as `car`.
    entrypoint: flows/full_car.py:full_car
    tags: [carparam]
    parameters: *default_parameters
    work_pool: *work_pool
    triggers:
      - type: event
        name: carparam car content changed
        enabled: true
        posture: Reactive
        threshold: 1
        match:
          prefect.resource.id: carparam.car.*
        expect:
          - carparam.car.changed
        parameters:
          car: "{{ event.resource['carparam.car-dir'] }}"

  - name: laptime
    description: Lap time of a car's workbook on a track file (set `car` to its output or car folder, `track` to a CSV).
    entrypoint: flows/laptime.py:laptime
    tags: [carparam]
    parameters:
      car: out/f3-ref
      track: data/tracks/carparam_park.csv
      out: out
    work_pool: *work_pool
