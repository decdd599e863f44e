# A nightly run (skycast nightly serve / skycast reprocess): sites, their data sources, stages.
# Paths are absolute or relative to the configs folder; {day} is the site's solar day.
sites:
  - id: twin-ucsd                      # the synthetic twin's demo site (configs/twin/demo.yaml)
    sources:
      - {kind: twin, scene: twin/demo.yaml}
    options:
      calibrate: {refresh_days: 30, drift_check: true}
      detect: {method: auto, csl_refresh: true}
      motion: {block_size: 30}
      height: {pairs: [pairs/twin-demo.yaml], every_s: 300}
      forecast: {domain: twin-ucsd-demo}   # configs/domains/twin-ucsd-demo.yaml
  # a real camera: one folder of images per solar day, and its sensor files
  # - id: wahrsis-ntu
  #   site_config: sites/wahrsis-ntu.yaml
  #   sources:
  #     - {kind: images, instrument: instruments/wahrsis3.yaml, path: /data/wahrsis3/{day}}
  #     - {kind: sensors, network: pyrano, path: /data/pyrano/{day}*.csv, format: auto}
stages: [ingest, calibrate, detect, motion, height, forecast, verify, report]
schedule: {cron: "30 3 * * *", timezone: UTC, lag_days: 1}
lock_stale_s: 3600
