# An electronics line: a component store, a conveyor shuttle, a pick-and-place cell with
# reflow, a glue dispenser, an AOI station and a packaging/shipping station.
id: pcb_line
name: SMT electronics assembly line
description: >-
  Bare printed circuit boards come from a dry store, a conveyor shuttle carries them to a
  glue dispenser, a pick-and-place machine with a reflow oven, an automated optical
  inspection and a packaging station that packs and ships boards.

materials:
  - {name: fr4, synonyms: [fr4, fr-4, fiberglass, glass epoxy]}
  - {name: polyimide, synonyms: [polyimide, kapton, flex]}
  - {name: metal_core, synonyms: [metal core, mcpcb, ims]}
shapes: [board, panel]

features:
  - {name: glued, description: "adhesive dots have been dispensed on the board"}
  - {name: populated, description: "components have been placed on the board"}
  - {name: soldered, description: "the board has been reflow soldered"}
  - {name: packed, description: "the board has been packed"}
checks:
  - {name: incoming_ok, description: "the bare board has passed incoming inspection"}
  - {name: aoi_passed, description: "the board has passed automated optical inspection"}

rules:
  - {id: E1, kind: starts_with, text: "Begin by taking a board out of the dry store.", params: {kinds: [retrieve]}}
  - {id: E2, kind: ends_with, text: "End by storing the board or shipping it from the packaging station.", params: {kinds: [store, ship]}}
  - {id: E3, kind: transport_between_modules, text: "The shuttle carries boards between stations."}
  - {id: E4, kind: check_before_processing, text: "A bare board is inspected before processing.", params: {check: incoming_ok, when: "not wp.returned and len(wp.features) == 0"}}
  - {id: E5, kind: check_after_processing, text: "Every board passes AOI after its last process.", params: {check: aoi_passed}}
  - {id: E6, kind: order, text: "Glue comes before placement, placement before soldering, packing last.", params: {first: [glued], then: [populated]}}
  - {id: E7, kind: order, text: "Soldering comes after placement.", params: {first: [populated], then: [soldered]}}
  - {id: E8, kind: order, text: "Packing comes after every other process.", params: {first: [glued, populated, soldered], then: [packed]}}
  - {id: E9, kind: only_necessary, text: "Only the necessary steps."}

modules:
  - id: drystore_1
    name: dry store
    kind: storage
    description: A nitrogen dry cabinet for bare and finished boards.
    position: {x: 0.0, y: 0.0}
    places: [{name: hatch}, {name: S01}, {name: S02}, {name: S03}, {name: S04}, {name: S05}, {name: S06}, {name: S07}, {name: S08}, {name: S09}, {name: S10}]
    components:
      - id: drystore_arm
        name: cabinet arm
        kind: gripper
        functionalities:
          - name: take_out
            description: move the board in the given shelf to the hatch
            message: "{module} has taken {workpiece} out of shelf {shelf}."
            parameters:
              - {name: shelf, type: enum, enum: [S01, S02, S03, S04, S05, S06, S07, S08, S09, S10], description: "the shelf"}
            preconditions:
              - {expr: "holds(shelf)", text: "the shelf must hold a board"}
              - {expr: "free('hatch')", text: "the hatch must be empty"}
            effects:
              - {expr: "move(shelf, 'hatch')"}
            duration_s: 6
          - name: put_in
            description: move the board at the hatch into the given free shelf
            message: "{module} has put {workpiece} into shelf {shelf}."
            parameters:
              - {name: shelf, type: enum, enum: [S01, S02, S03, S04, S05, S06, S07, S08, S09, S10], description: "the shelf"}
            preconditions:
              - {expr: "holds('hatch')", text: "the hatch must hold a board"}
              - {expr: "free(shelf)", text: "the shelf must be empty"}
            effects:
              - {expr: "move('hatch', shelf)"}
            duration_s: 6
    skills:
      - id: D1
        name: take a board out of the dry store
        description: take a board out of the dry store to its hatch
        kind: retrieve
        keywords: [take out, fetch]
        realised_by: [take_out]
        parameters: [{name: workpiece, type: workpiece, description: "the board"}]
      - id: D2
        name: put a board into the dry store
        description: put the board at the hatch into a free shelf
        kind: store
        keywords: [store, put away, keep]
        realised_by: [put_in]
        parameters: [{name: workpiece, type: workpiece, description: "the board"}]

  - id: shuttle_1
    name: conveyor shuttle
    kind: transport
    description: A shuttle on a rail conveyor that carries one board on its carrier.
    position: {x: 2.0, y: 1.0}
    places: [{name: carrier}]
    state:
      - {name: location, type: module, values: [home, exit], initial: drystore_1}
      - {name: docked, type: bool, initial: false}
    components:
      - id: shuttle_ctrl
        name: shuttle controller
        kind: logical
        functionalities:
          - name: drive_to
            description: drive to a station and latch on
            message: "{module} has latched at {target}."
            parameters:
              - {name: target, type: module, description: "the station"}
            preconditions:
              - {expr: "not docked", text: "must not be latched"}
              - {expr: "kind(target) != 'transport'", text: "target must be a station"}
            effects:
              - {expr: "location = target"}
              - {expr: "docked = true"}
            duration_s: 3
            travel_to: target
          - name: pick_up
            description: take the board from the latched station
            message: "{module} has picked up {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "must be latched"}
              - {expr: "free('carrier')", text: "carrier must be empty"}
              - {expr: "holds_at(location)", text: "station must hold a board"}
              - {expr: "ready(location)", text: "station must be ready"}
            effects:
              - {expr: "move(at(location), 'carrier')"}
            duration_s: 2
          - name: drop_off
            description: give the board to the latched station
            message: "{module} has dropped off {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "must be latched"}
              - {expr: "holds('carrier')", text: "must carry a board"}
              - {expr: "free_at(location)", text: "station must have room"}
              - {expr: "ready(location)", text: "station must be ready"}
            effects:
              - {expr: "move('carrier', at(location))"}
            duration_s: 2
          - name: unlatch
            description: unlatch from the station
            message: "{module} has unlatched from {location}."
            preconditions:
              - {expr: "docked", text: "must be latched"}
            effects:
              - {expr: "docked = false"}
            duration_s: 1
    skills:
      - id: C1
        name: convey a board
        description: carry a board between two stations
        kind: transport
        keywords: [convey, move, carry]
        realised_by: [drive_to, pick_up, unlatch, drop_off]
        parameters:
          - {name: from, type: module, description: "from"}
          - {name: to, type: module, description: "to"}

  - id: glue_1
    name: glue dispenser
    kind: dispenser
    description: A jetting dispenser that places adhesive dots.
    position: {x: 4.0, y: 0.0}
    places: [{name: nest}]
    state:
      - {name: adhesive, type: enum, values: [none, epoxy, uv_acrylic, silicone], initial: none}
    material_limits:
      glue: [fr4, metal_core]
    components:
      - id: glue_head
        name: jetting head
        kind: dispenser
        functionalities:
          - name: load_adhesive
            description: load an adhesive cartridge
            message: "{module} has loaded {adhesive} adhesive."
            parameters:
              - {name: adhesive, type: enum, enum: [epoxy, uv_acrylic, silicone], default: epoxy, required: false, description: "the adhesive"}
            effects:
              - {expr: "adhesive = adhesive"}
            duration_s: 5
          - name: dispense
            description: dispense adhesive dots on the board
            message: "{module} has dispensed {dots} dots of {dot_mm} mm at {speed_mm_s} mm/s on {workpiece}."
            parameters:
              - {name: dots, type: int, minimum: 1, maximum: 500, default: 20, required: false, description: "the number of dots"}
              - {name: dot_mm, type: float, minimum: 0.2, maximum: 2.0, default: 0.5, required: false, unit: mm, description: "the dot diameter"}
              - {name: speed_mm_s, type: float, minimum: 5, maximum: 100, default: 30, required: false, unit: mm/s, description: "the dispensing speed"}
            preconditions:
              - {expr: "holds('nest')", text: "a board must be in the nest"}
              - {expr: "adhesive != 'none'", text: "an adhesive must be loaded"}
              - {expr: "wp.material in limits('glue')", text: "flex boards cannot be glued here"}
            effects:
              - {expr: "add_feature('glued')"}
            duration_s: 20
    skills:
      - id: G1
        name: dispense glue
        description: dispense adhesive dots on the board
        kind: process
        keywords: [glue, glued, adhesive, dispense, dispensing, underfill]
        realised_by: [load_adhesive, dispense]
        adds_features: [glued]
        material_limit: glue

  - id: smt_1
    name: pick-and-place and reflow cell
    kind: smt
    description: A pick-and-place machine feeding a reflow oven.
    position: {x: 6.0, y: 0.0}
    places: [{name: conveyor_in}]
    state:
      - {name: oven, type: enum, values: [cold, hot], initial: cold}
    handover: {expr: "oven == 'cold'", text: "the oven has cooled"}
    material_limits:
      place: [fr4, polyimide, metal_core]
      reflow: [fr4, metal_core, polyimide]
    components:
      - id: pnp_head
        name: placement head
        kind: placer
        functionalities:
          - name: place_components
            description: place the components of the given side on the board
            message: "{module} has placed components on side {side} of {workpiece} at {rate_cph} cph."
            parameters:
              - {name: side, type: enum, enum: [top, bottom], default: top, required: false, description: "the board side"}
              - {name: rate_cph, type: int, minimum: 1000, maximum: 30000, default: 12000, required: false, unit: 1/h, description: "the placement rate in components per hour"}
            preconditions:
              - {expr: "holds('conveyor_in')", text: "a board must be on the conveyor"}
              - {expr: "wp.material in limits('place')", text: "the material must be placeable"}
            effects:
              - {expr: "add_feature('populated')"}
            duration_s: 60
      - id: reflow_oven
        name: reflow oven
        kind: oven
        functionalities:
          - name: heat
            description: heat the oven to the profile
            message: "{module} has heated to {peak_c} C with the {profile} profile."
            parameters:
              - {name: profile, type: enum, enum: [lead_free, leaded, low_temp], default: lead_free, required: false, description: "the solder profile"}
              - {name: peak_c, type: int, minimum: 180, maximum: 260, default: 245, required: false, unit: C, description: "the peak temperature"}
            preconditions:
              - {expr: "oven == 'cold'", text: "the oven must be cold"}
            effects:
              - {expr: "oven = 'hot'"}
            duration_s: 30
          - name: reflow
            description: run the board through the reflow oven
            message: "{module} has reflow soldered {workpiece}."
            preconditions:
              - {expr: "oven == 'hot'", text: "the oven must be hot"}
              - {expr: "wp.material in limits('reflow')", text: "the material must survive reflow"}
            effects:
              - {expr: "add_feature('soldered')"}
            duration_s: 90
          - name: cool
            description: let the oven cool
            message: "{module} has cooled down."
            preconditions:
              - {expr: "oven == 'hot'", text: "the oven must be hot"}
            effects:
              - {expr: "oven = 'cold'"}
            duration_s: 20
    skills:
      - id: PP
        name: place components
        description: place SMD components on the board
        kind: process
        keywords: [place, placement, populate, populated, assemble, assembly, components, pick and place, smd, stuff]
        realised_by: [place_components]
        adds_features: [populated]
        material_limit: place
      - id: RF
        name: reflow soldering
        description: solder the placed components in the reflow oven
        kind: process
        keywords: [solder, soldered, soldering, reflow]
        realised_by: [heat, reflow, cool]
        adds_features: [soldered]
        material_limit: reflow

  - id: aoi_1
    name: optical inspection
    kind: inspection
    description: An AOI camera station.
    position: {x: 6.0, y: 3.0}
    places: [{name: stage}]
    material_limits:
      inspect: [fr4, polyimide, metal_core]
    components:
      - id: aoi_cam
        name: AOI camera
        kind: camera
        functionalities:
          - name: incoming_inspect
            description: inspect a bare board
            message: "{module} has inspected bare board {workpiece}."
            preconditions:
              - {expr: "holds('stage')", text: "a board must be on the stage"}
              - {expr: "wp.material in limits('inspect')", text: "material must be inspectable"}
            effects:
              - {expr: "add_check('incoming_ok')"}
            duration_s: 10
          - name: aoi_scan
            description: scan the board for defects
            message: "{module} has scanned {workpiece} at {resolution_um} um."
            parameters:
              - {name: resolution_um, type: int, minimum: 5, maximum: 50, default: 15, required: false, unit: um, description: "the camera resolution"}
            preconditions:
              - {expr: "holds('stage')", text: "a board must be on the stage"}
            effects:
              - {expr: "add_check('aoi_passed')"}
            duration_s: 25
    skills:
      - id: A1
        name: incoming inspection
        description: inspect a bare board before processing
        kind: check
        keywords: [incoming, bare board]
        realised_by: [incoming_inspect]
        preconditions:
          - {expr: "not wp.returned and len(wp.features) == 0", text: "only bare boards"}
        adds_checks: [incoming_ok]
        material_limit: inspect
      - id: A2
        name: automated optical inspection
        description: optical inspection of the finished board
        kind: check
        keywords: [aoi, optical inspection, inspect, inspection, check, test]
        realised_by: [aoi_scan]
        adds_checks: [aoi_passed]

  - id: pack_1
    name: packaging station
    kind: packaging
    description: Packs boards and hands them to the carrier for shipping.
    position: {x: 3.0, y: 4.0}
    places: [{name: table}]
    components:
      - id: pack_ctrl
        name: packer
        kind: packer
        functionalities:
          - name: pack
            description: pack the board
            message: "{module} has packed {workpiece} in {packaging}."
            parameters:
              - {name: packaging, type: enum, enum: [esd_bag, tray, blister_pack], default: esd_bag, required: false, description: "the packaging"}
            preconditions:
              - {expr: "holds('table')", text: "a board must be on the table"}
            effects:
              - {expr: "add_feature('packed')"}
            duration_s: 15
          - name: hand_to_carrier
            description: hand the packed product to the parcel carrier
            message: "{module} has shipped {workpiece}."
            preconditions:
              - {expr: "holds('table')", text: "a board must be on the table"}
            effects:
              - {expr: "move('table', outside())"}
            duration_s: 10
    skills:
      - id: K1
        name: pack a board
        description: pack the board for delivery
        kind: process
        keywords: [pack, packed, packing, package, bag]
        realised_by: [pack]
        adds_features: [packed]
      - id: K2
        name: ship a board
        description: hand the board to the parcel carrier (ship it to the customer)
        kind: ship
        keywords: [ship, send, deliver, dispatch, customer]
        realised_by: [hand_to_carrier]

stock:
  - {id: pcb-101, material: fr4, shape: board, location: {module: drystore_1, place: S01}}
  - {id: pcb-102, material: fr4, shape: board, location: {module: drystore_1, place: S02}}
  - {id: pcb-103, material: fr4, shape: board, location: {module: drystore_1, place: S03}}
  - {id: pcb-104, material: fr4, shape: panel, location: {module: drystore_1, place: S04}}
  - {id: flex-201, material: polyimide, shape: board, location: {module: drystore_1, place: S05}}
  - {id: flex-202, material: polyimide, shape: board, location: {module: drystore_1, place: S06}}
  - {id: mc-301, material: metal_core, shape: board, location: {module: drystore_1, place: S07}}
