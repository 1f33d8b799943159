defaults:
  - record_schema
  - _self_

series_every_s: null
rrd: false
rrd_dir: outputs/rrd
