# The public disturbance suite (issue 10): what a real plant does to an order, and the end the
# MES must reach. `flexprod bench --disturbances` runs it through the whole stack; see
# flexprod/bench/disturbances.py for the format and the metrics.
cases:
  # --- a quality test finds a defect: the feature is made again (rework) -----------------
  - id: defect-coat
    kind: quality_defect
    task: coat a steel sheet red
    faults: [{module: inspection_1, functionality: test_quality, mode: defect, feature: coated}]
    expect: {state: done, recovery: [rework], location: storage_1}
  - id: defect-printed-logo
    kind: quality_defect
    task: print a logo on an aluminium sheet with paint
    faults: [{module: inspection_1, functionality: test_quality, mode: defect, feature: painted_pattern}]
    expect: {state: done, recovery: [rework], location: storage_1}
  - id: defect-coat-after-drilling
    kind: quality_defect
    task: drill a hole into a wooden sheet and coat it blue
    faults: [{module: inspection_1, functionality: test_quality, mode: defect, feature: coated}]
    expect: {state: done, recovery: [rework], location: storage_1}
  - id: defect-polish
    kind: quality_defect
    task: polish a steel sheet
    faults: [{module: inspection_1, functionality: test_quality, mode: defect, feature: polished}]
    expect: {state: done, recovery: [rework], location: storage_1}
  - id: defect-engraving
    kind: quality_defect
    task: engrave a logo into a wooden sheet
    faults: [{module: inspection_1, functionality: test_quality, mode: defect}]
    expect: {state: done, recovery: [rework], location: storage_1}
  - id: defect-twice
    kind: quality_defect
    task: coat a steel sheet red
    faults: [{module: inspection_1, functionality: test_quality, mode: defect, feature: coated, count: 2}]
    expect: {state: held, recovery: [rework, return_to_storage], location: storage_1}

  # --- the raw-material check rejects the piece: scrap it, make the product from new stock
  - id: faulty-steel
    kind: faulty_material
    task: produce a steel sheet with a hole
    faults: [{module: inspection_1, functionality: check_raw_material, mode: faulty_material}]
    expect: {state: done, recovery: [scrap_and_replace], location: storage_1}
  - id: faulty-plastic
    kind: faulty_material
    task: coat a plastic sheet green
    faults: [{module: inspection_1, functionality: check_raw_material, mode: faulty_material}]
    expect: {state: done, recovery: [scrap_and_replace], location: storage_1}
  - id: faulty-wood-nameplate
    kind: faulty_material
    task: mill a wooden nameplate
    faults: [{module: inspection_1, functionality: check_raw_material, mode: faulty_material}]
    expect: {state: done, recovery: [scrap_and_replace], location: storage_1}
  - id: faulty-all-steel
    kind: faulty_material
    task: produce a steel sheet with a hole
    faults: [{module: inspection_1, functionality: check_raw_material, mode: faulty_material, count: 3}]
    expect: {state: held, recovery: [scrap_and_replace, return_to_storage], location: storage_1}

  # --- a tool breaks: route around it if the plant has another machine, else bring back ---
  - id: broken-drill
    kind: broken_tool
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, functionality: drill, mode: broken_tool}]
    expect: {state: held, recovery: [return_to_storage], location: storage_1}
  - id: broken-mill
    kind: broken_tool
    task: mill an aluminium nameplate
    faults: [{module: cnc_1, functionality: mill, mode: broken_tool}]
    expect: {state: held, recovery: [return_to_storage], location: storage_1}
  - id: broken-laser
    kind: broken_tool
    task: engrave a logo into a steel sheet
    faults: [{module: laser_1, functionality: engrave, mode: broken_tool}]
    expect: {state: held, recovery: [return_to_storage], location: storage_1}
  - id: broken-spray-gun
    kind: broken_tool
    task: coat a wooden sheet yellow
    faults: [{module: painting_1, functionality: coat, mode: broken_tool}]
    expect: {state: held, recovery: [return_to_storage], location: storage_1}
  - id: broken-drill-second-cnc
    kind: broken_tool
    plant: ias_lab_redundant
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, functionality: drill, mode: broken_tool}]
    expect: {state: done, recovery: [route_around], location: storage_1, via: cnc_2}
  - id: broken-polish-second-cnc
    kind: broken_tool
    plant: ias_lab_redundant
    task: polish an aluminium sheet
    faults: [{module: cnc_1, functionality: polish, mode: broken_tool}]
    expect: {state: done, recovery: [route_around], location: storage_1, via: cnc_2}

  # --- a module goes offline for maintenance ---------------------------------------------
  - id: offline-cnc-second-cnc   # planned around from the start: its status says it is down
    kind: offline
    plant: ias_lab_redundant
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, mode: offline}]
    expect: {state: done, recovery: [], location: storage_1, via: cnc_2}
  - id: offline-cnc-window
    kind: offline
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, mode: offline, for_s: 200}]
    expect: {state: done, recovery: [], location: storage_1}
  - id: offline-inspection-window
    kind: offline
    task: coat a steel sheet red
    faults: [{module: inspection_1, mode: offline, for_s: 100}]
    expect: {state: done, recovery: [], location: storage_1}
  - id: offline-painting
    kind: offline
    task: coat a wooden sheet yellow
    faults: [{module: painting_1, mode: offline}]
    expect: {state: held, recovery: [return_to_storage], location: storage_1}

  # --- a robot must recharge: wait for it -------------------------------------------------
  - id: recharge-robot
    kind: recharge
    task: produce a steel sheet with a hole
    faults: [{module: robotino_7, mode: recharge, for_s: 120}]
    expect: {state: done, recovery: [], location: storage_1}
  - id: recharge-robot-short
    kind: recharge
    task: coat a plastic sheet green
    faults: [{module: robotino_7, mode: recharge, for_s: 30}]
    expect: {state: done, recovery: [], location: storage_1}
  - id: recharge-second-robot
    kind: recharge
    plant: ias_lab_redundant
    task: produce a steel sheet with a hole
    faults: [{module: robotino_1, mode: recharge, for_s: 60}]
    expect: {state: done, recovery: [], location: storage_1}

  # --- transient faults: retried with backoff ---------------------------------------------
  - id: transient-drill-once
    kind: transient
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, functionality: drill, mode: once}]
    expect: {state: done, recovery: [], location: storage_1}
  - id: transient-coat-timeout
    kind: transient
    task: coat a steel sheet red
    faults: [{module: painting_1, functionality: coat, mode: timeout, after_s: 30}]
    expect: {state: done, recovery: [], location: storage_1}
  - id: transient-misread
    kind: transient
    task: polish a steel sheet
    faults: [{module: inspection_1, functionality: test_quality, mode: misread, count: 2}]
    expect: {state: done, recovery: [], location: storage_1}

  # --- permanent faults --------------------------------------------------------------------
  - id: fault-unload-mid-transport
    kind: fault
    task: produce a steel sheet with a hole
    faults: [{module: robotino_7, functionality: unload, mode: once, retryable: false}]
    expect: {state: done, recovery: [route_around], location: storage_1}
  - id: fault-drill
    kind: fault
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, functionality: drill, mode: always}]
    expect: {state: held, recovery: [return_to_storage], location: storage_1}
  - id: fault-drill-second-cnc
    kind: fault
    plant: ias_lab_redundant
    task: produce a steel sheet with a hole
    faults: [{module: cnc_1, functionality: drill, mode: always}]
    expect: {state: done, recovery: [route_around], location: storage_1, via: cnc_2}
