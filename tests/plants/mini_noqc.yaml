id: mini_shop
name: Mini shop without QC
description: Two racks, two AGVs, a QC station, a lathe-like machining cell and a grinding cell. No painting.

materials:
  - {name: brass, synonyms: [brass]}
  - {name: copper, synonyms: [copper, cu]}
  - {name: titanium, synonyms: [titanium, ti]}
shapes: [disc, rod]

features:
  - {name: bored, description: "a bore has been made"}
  - {name: faced, description: "the face has been turned flat"}
  - {name: ground, description: "the surface has been ground"}
checks:
  - {name: incoming_ok, description: "incoming material checked"}
  - {name: final_ok, description: "final inspection passed"}

rules:
  - {id: RA, kind: starts_with, text: "Begin by taking a part from a rack.", params: {kinds: [retrieve]}}
  - {id: RB, kind: ends_with, text: "End by putting the part in a rack.", params: {kinds: [store, ship]}}
  - {id: RC, kind: transport_between_modules, text: "Move parts between cells with an AGV."}
  - {id: RF, kind: order, text: "Grinding comes after machining.", params: {first: [bored, faced], then: [ground]}}
  - {id: RG, kind: only_necessary, text: "Only the necessary steps."}

modules:
  - id: rack_raw
    name: raw material rack
    kind: storage
    description: A rack for raw parts.
    position: {x: 0.0, y: 0.0}
    places: [{name: dock}, {name: R1}, {name: R2}, {name: R3}, {name: R4}, {name: R5}, {name: R6}]
    components:
      - id: rack_raw_arm
        name: rack arm
        kind: gripper
        functionalities:
          - name: pick
            description: move the part in the given bay to the dock
            message: "{module} has picked {workpiece} from bay {bay}."
            parameters:
              - {name: bay, type: enum, enum: [R1, R2, R3, R4, R5, R6], description: "the bay"}
            preconditions:
              - {expr: "holds(bay)", text: "the bay must hold a part"}
              - {expr: "free('dock')", text: "the dock must be empty"}
            effects:
              - {expr: "move(bay, 'dock')"}
            duration_s: 5
          - name: put
            description: move the part at the dock into the given free bay
            message: "{module} has put {workpiece} in bay {bay}."
            parameters:
              - {name: bay, type: enum, enum: [R1, R2, R3, R4, R5, R6], description: "the bay"}
            preconditions:
              - {expr: "holds('dock')", text: "the dock must hold a part"}
              - {expr: "free(bay)", text: "the bay must be empty"}
            effects:
              - {expr: "move('dock', bay)"}
            duration_s: 5
    skills:
      - id: GET
        name: take a part from the raw rack
        description: take a part out of the raw rack to its dock
        kind: retrieve
        keywords: [take, fetch]
        realised_by: [pick]
        parameters: [{name: workpiece, type: workpiece, description: "the part"}]
      - id: PUT
        name: put a part in the raw rack
        description: put the part at the dock into a free bay of the raw rack
        kind: store
        keywords: [store]
        realised_by: [put]
        parameters: [{name: workpiece, type: workpiece, description: "the part"}]

  - id: agv_a
    name: AGV Alpha
    kind: agv
    description: An automated guided vehicle.
    position: {x: 1.0, y: 1.0}
    places: [{name: deck}]
    state:
      - {name: location, type: module, values: [home, exit], initial: rack_raw}
      - {name: docked, type: bool, initial: false}
    technical_data: {speed_m_s: 1.0}
    components:
      - id: agv_a_ctrl
        name: AGV controller
        kind: logical
        functionalities: &agvfuncs
          - name: goto
            description: drive to a module and dock
            message: "{module} has docked with {target}."
            parameters:
              - {name: target, type: module, description: "the module"}
            preconditions:
              - {expr: "not docked", text: "must not be docked"}
              - {expr: "kind(target) != 'agv'", text: "target must not be a vehicle"}
            effects:
              - {expr: "location = target"}
              - {expr: "docked = true"}
            duration_s: 4
            travel_to: target
          - name: take
            description: take the part from the docked module
            message: "{module} has taken {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "must be docked"}
              - {expr: "free('deck')", text: "deck must be empty"}
              - {expr: "holds_at(location)", text: "module must hold a part"}
              - {expr: "ready(location)", text: "module must be ready"}
            effects:
              - {expr: "move(at(location), 'deck')"}
            duration_s: 3
          - name: give
            description: give the part to the docked module
            message: "{module} has given {workpiece} to {location}."
            preconditions:
              - {expr: "docked", text: "must be docked"}
              - {expr: "holds('deck')", text: "must carry a part"}
              - {expr: "free_at(location)", text: "module must have room"}
              - {expr: "ready(location)", text: "module must be ready"}
            effects:
              - {expr: "move('deck', at(location))"}
            duration_s: 3
          - name: release
            description: undock
            message: "{module} has undocked from {location}."
            preconditions:
              - {expr: "docked", text: "must be docked"}
            effects:
              - {expr: "docked = false"}
            duration_s: 1
    skills:
      - id: MV
        name: move a part
        description: move a part between two modules
        kind: transport
        keywords: [move, carry]
        realised_by: [goto, take, release, give]
        parameters:
          - {name: from, type: module, description: "from"}
          - {name: to, type: module, description: "to"}

  - id: agv_b
    name: AGV Beta
    kind: agv
    description: A second automated guided vehicle.
    position: {x: 4.0, y: 4.0}
    places: [{name: deck}]
    state:
      - {name: location, type: module, values: [home, exit], initial: rack_raw}
      - {name: docked, type: bool, initial: false}
    technical_data: {speed_m_s: 0.8}
    components:
      - id: agv_b_ctrl
        name: AGV controller
        kind: logical
        functionalities: *agvfuncs
    skills:
      - id: MV
        name: move a part
        description: move a part between two modules
        kind: transport
        keywords: [move, carry]
        realised_by: [goto, take, release, give]
        parameters:
          - {name: from, type: module, description: "from"}
          - {name: to, type: module, description: "to"}

  - id: turning_1
    name: turning cell
    kind: lathe
    description: A CNC lathe that bores and faces discs and rods.
    position: {x: 6.0, y: 0.0}
    places: [{name: chuck}]
    state:
      - {name: chucked, type: bool, initial: false}
    handover: {expr: "not chucked", text: "the chuck is open"}
    material_limits:
      bore: [brass, copper, titanium]
      face: [brass, copper]
    components:
      - id: lathe_ctrl
        name: lathe controller
        kind: controller
        functionalities:
          - name: chuck
            description: close the chuck on the part
            message: "{module} has chucked {workpiece}."
            preconditions:
              - {expr: "holds('chuck')", text: "a part must be in the chuck"}
              - {expr: "not chucked", text: "must not be chucked"}
            effects:
              - {expr: "chucked = true"}
            duration_s: 2
          - name: bore
            description: bore a hole along the axis of the part
            message: "{module} has bored {workpiece} to {bore_mm} mm at {feed_mm_rev} mm/rev."
            parameters:
              - {name: bore_mm, type: float, minimum: 3, maximum: 40, default: 10, required: false, unit: mm, description: "the bore diameter"}
              - {name: feed_mm_rev, type: float, minimum: 0.05, maximum: 0.5, default: 0.1, required: false, unit: mm/rev, description: "the feed"}
            preconditions:
              - {expr: "chucked", text: "the part must be chucked"}
              - {expr: "wp.material in limits('bore')", text: "material must be boreable"}
            effects:
              - {expr: "add_feature('bored')"}
            duration_s: 30
          - name: face
            description: turn the face of the part flat
            message: "{module} has faced {workpiece} removing {stock_mm} mm."
            parameters:
              - {name: stock_mm, type: float, minimum: 0.1, maximum: 3, default: 0.5, required: false, unit: mm, description: "the material removed"}
            preconditions:
              - {expr: "chucked", text: "the part must be chucked"}
              - {expr: "wp.material in limits('face')", text: "titanium cannot be faced here"}
            effects:
              - {expr: "add_feature('faced')"}
            duration_s: 20
          - name: unchuck
            description: open the chuck
            message: "{module} has released {workpiece}."
            preconditions:
              - {expr: "chucked", text: "must be chucked"}
            effects:
              - {expr: "chucked = false"}
            duration_s: 2
    skills:
      - id: BR
        name: boring
        description: bore a hole through the part
        kind: process
        keywords: [bore, boring, hole, drill, drilled]
        realised_by: [chuck, bore, unchuck]
        adds_features: [bored]
        material_limit: bore
      - id: FC
        name: facing
        description: turn the face of the part flat
        kind: process
        keywords: [face, facing, flat, faced]
        realised_by: [chuck, face, unchuck]
        adds_features: [faced]
        material_limit: face

  - id: grinder_1
    name: surface grinder
    kind: grinding
    description: A surface grinding cell.
    position: {x: 6.0, y: 5.0}
    places: [{name: bed}]
    state:
      - {name: wheel, type: enum, values: [stopped, running], initial: stopped}
    handover: {expr: "wheel == 'stopped'", text: "the wheel is stopped"}
    material_limits:
      grind: [brass, titanium]
    components:
      - id: grinder_ctrl
        name: grinder controller
        kind: controller
        functionalities:
          - name: wheel_on
            description: start the grinding wheel
            message: "{module} has started the wheel."
            preconditions:
              - {expr: "wheel == 'stopped'", text: "wheel must be stopped"}
            effects:
              - {expr: "wheel = 'running'"}
            duration_s: 2
          - name: grind
            description: grind the surface of the part to the given roughness
            message: "{module} has ground {workpiece} to Ra {roughness_um} um with grit {grit}."
            parameters:
              - {name: roughness_um, type: float, minimum: 0.2, maximum: 3.2, default: 0.8, required: false, unit: um, description: "the target roughness Ra"}
              - {name: grit, type: enum, enum: [coarse, medium, fine], default: medium, required: false, description: "the wheel grit"}
            preconditions:
              - {expr: "wheel == 'running'", text: "wheel must run"}
              - {expr: "holds('bed')", text: "a part must be on the bed"}
              - {expr: "wp.material in limits('grind')", text: "copper cannot be ground (it clogs the wheel)"}
            effects:
              - {expr: "add_feature('ground')"}
            duration_s: 40
          - name: wheel_off
            description: stop the grinding wheel
            message: "{module} has stopped the wheel."
            preconditions:
              - {expr: "wheel == 'running'", text: "wheel must run"}
            effects:
              - {expr: "wheel = 'stopped'"}
            duration_s: 2
    skills:
      - id: GR
        name: grinding
        description: grind the surface of the part smooth
        kind: process
        keywords: [grind, ground, grinding, smooth, surface finish]
        realised_by: [wheel_on, grind, wheel_off]
        adds_features: [ground]
        material_limit: grind

stock:
  - {id: brass-d1, material: brass, shape: disc, location: {module: rack_raw, place: R1}}
  - {id: brass-d2, material: brass, shape: disc, location: {module: rack_raw, place: R2}}
  - {id: cu-r1, material: copper, shape: rod, location: {module: rack_raw, place: R3}}
  - {id: cu-d1, material: copper, shape: disc, location: {module: rack_raw, place: R4}}
  - {id: ti-r1, material: titanium, shape: rod, location: {module: rack_raw, place: R5}}
