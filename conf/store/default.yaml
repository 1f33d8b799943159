defaults:
  - store_schema
  - _self_

root: outputs/store
