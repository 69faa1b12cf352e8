# A furniture workshop: a raw timber rack, a finished goods shelf, a trolley AGV, a panel saw,
# a wide belt sander, a CNC router and a spray booth. No inspection station.
id: furniture_shop
name: Oakfield furniture workshop
description: >-
  Boards come from the raw timber rack, are cut on the panel saw, profiled on the CNC router,
  sanded and sprayed, and go to the finished goods shelf or onto the delivery van.

materials:
  - {name: oak, synonyms: [oak, solid oak, oaken]}
  - {name: birch_plywood, synonyms: [birch plywood, plywood, birch ply, ply]}
  - {name: mdf, synonyms: [mdf, fibreboard, fiberboard]}
shapes: [board, panel, strip]

features:
  - {name: cut_to_size, description: "the piece has been sawn to size"}
  - {name: routed, description: "an edge profile has been routed"}
  - {name: sanded, description: "the surface has been sanded"}
  - {name: sprayed, description: "the piece has been spray painted"}
checks: []

rules:
  - {id: W1, kind: starts_with, text: "Begin by taking a piece from a rack.", params: {kinds: [retrieve]}}
  - {id: W2, kind: ends_with, text: "End by putting the piece on a shelf or into the van.", params: {kinds: [store, ship]}}
  - {id: W3, kind: transport_between_modules, text: "The trolley moves pieces between machines."}
  - {id: W4, kind: order, text: "Sawing comes before routing and sanding.", params: {first: [cut_to_size], then: [routed, sanded]}}
  - {id: W5, kind: order, text: "Spraying comes after every other process.", params: {first: [cut_to_size, routed, sanded], then: [sprayed]}}
  - {id: W6, kind: only_necessary, text: "Only the necessary steps."}

modules:
  - id: raw_rack
    name: raw timber rack
    kind: storage
    description: A cantilever rack for raw boards.
    position: {x: 0.0, y: 0.0}
    places: [{name: dock}, {name: R1}, {name: R2}, {name: R3}, {name: R4}, {name: R5}, {name: R6}]
    components:
      - id: raw_rack_lift
        name: rack lift
        kind: gripper
        functionalities:
          - name: lift_out
            description: move the board in the given bay to the dock
            message: "{module} has lifted {workpiece} out of bay {bay}."
            parameters:
              - {name: bay, type: enum, enum: [R1, R2, R3, R4, R5, R6], description: "the bay"}
            preconditions:
              - {expr: "holds(bay)", text: "the bay must hold a board"}
              - {expr: "free('dock')", text: "the dock must be empty"}
            effects:
              - {expr: "move(bay, 'dock')"}
            duration_s: 10
          - name: lift_in
            description: move the board at the dock into the given free bay
            message: "{module} has put {workpiece} in bay {bay}."
            parameters:
              - {name: bay, type: enum, enum: [R1, R2, R3, R4, R5, R6], description: "the bay"}
            preconditions:
              - {expr: "holds('dock')", text: "the dock must hold a board"}
              - {expr: "free(bay)", text: "the bay must be empty"}
            effects:
              - {expr: "move('dock', bay)"}
            duration_s: 10
    skills:
      - id: RGET
        name: take a board from the raw rack
        description: take a raw board out of the rack
        kind: retrieve
        keywords: [take, fetch]
        realised_by: [lift_out]
        parameters: [{name: workpiece, type: workpiece, description: "the board"}]
      - id: RPUT
        name: put a board in the raw rack
        description: put a board back into the raw rack
        kind: store
        keywords: [store, put back]
        realised_by: [lift_in]
        parameters: [{name: workpiece, type: workpiece, description: "the board"}]

  - id: finished_shelf
    name: finished goods shelf
    kind: storage
    description: A shelf for finished furniture parts.
    position: {x: 0.0, y: 6.0}
    places: [{name: dock}, {name: F1}, {name: F2}, {name: F3}, {name: F4}, {name: F5}, {name: F6}]
    components:
      - id: finished_lift
        name: shelf lift
        kind: gripper
        functionalities:
          - name: shelf_out
            description: move the piece on the given shelf to the dock
            message: "{module} has taken {workpiece} from shelf {shelf}."
            parameters:
              - {name: shelf, type: enum, enum: [F1, F2, F3, F4, F5, F6], description: "the shelf"}
            preconditions:
              - {expr: "holds(shelf)", text: "the shelf must hold a piece"}
              - {expr: "free('dock')", text: "the dock must be empty"}
            effects:
              - {expr: "move(shelf, 'dock')"}
            duration_s: 8
          - name: shelf_in
            description: move the piece at the dock onto the given free shelf
            message: "{module} has put {workpiece} on shelf {shelf}."
            parameters:
              - {name: shelf, type: enum, enum: [F1, F2, F3, F4, F5, F6], description: "the shelf"}
            preconditions:
              - {expr: "holds('dock')", text: "the dock must hold a piece"}
              - {expr: "free(shelf)", text: "the shelf must be empty"}
            effects:
              - {expr: "move('dock', shelf)"}
            duration_s: 8
    skills:
      - id: FGET
        name: take a piece from the finished shelf
        description: take a finished piece from the shelf
        kind: retrieve
        keywords: [take]
        realised_by: [shelf_out]
        parameters: [{name: workpiece, type: workpiece, description: "the piece"}]
      - id: FPUT
        name: put a piece on the finished shelf
        description: put the finished piece on a free shelf
        kind: store
        keywords: [store, finished]
        realised_by: [shelf_in]
        parameters: [{name: workpiece, type: workpiece, description: "the piece"}]

  - id: trolley_1
    name: trolley AGV
    kind: transport
    description: An AGV trolley that carries one piece and drives to the delivery van.
    position: {x: 2.0, y: 3.0}
    places: [{name: bed}]
    state:
      - {name: location, type: module, values: [home, exit], initial: raw_rack}
      - {name: docked, type: bool, initial: false}
    components:
      - id: trolley_ctrl
        name: trolley controller
        kind: logical
        functionalities:
          - name: go
            description: drive to a machine and dock
            message: "{module} has docked at {target}."
            parameters:
              - {name: target, type: module, description: "the machine"}
            preconditions:
              - {expr: "not docked", text: "must not be docked"}
              - {expr: "kind(target) != 'transport'", text: "target must be a machine"}
            effects:
              - {expr: "location = target"}
              - {expr: "docked = true"}
            duration_s: 8
            travel_to: target
          - name: load
            description: take the piece from the docked machine
            message: "{module} has loaded {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "must be docked"}
              - {expr: "free('bed')", text: "bed must be empty"}
              - {expr: "holds_at(location)", text: "machine must hold a piece"}
              - {expr: "ready(location)", text: "machine must be ready"}
            effects:
              - {expr: "move(at(location), 'bed')"}
            duration_s: 4
          - name: unload
            description: give the piece to the docked machine
            message: "{module} has unloaded {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "must be docked"}
              - {expr: "holds('bed')", text: "must carry a piece"}
              - {expr: "free_at(location)", text: "machine must have room"}
              - {expr: "ready(location)", text: "machine must be ready"}
            effects:
              - {expr: "move('bed', at(location))"}
            duration_s: 4
          - name: undock
            description: undock
            message: "{module} has undocked from {location}."
            preconditions:
              - {expr: "docked", text: "must be docked"}
            effects:
              - {expr: "docked = false"}
            duration_s: 1
          - name: to_van
            description: drive the piece out to the delivery van
            message: "{module} has loaded {workpiece} into the delivery van."
            preconditions:
              - {expr: "not docked", text: "must not be docked"}
              - {expr: "holds('bed')", text: "must carry a piece"}
            effects:
              - {expr: "move('bed', outside())"}
              - {expr: "location = 'exit'"}
            duration_s: 30
    skills:
      - id: TR
        name: move a piece
        description: move a piece between two machines
        kind: transport
        keywords: [move, carry, bring]
        realised_by: [go, load, undock, unload]
        parameters:
          - {name: from, type: module, description: "from"}
          - {name: to, type: module, description: "to"}
      - id: VAN
        name: deliver a piece
        description: put the piece into the delivery van (ship it to the customer)
        kind: ship
        keywords: [ship, deliver, delivery, van, send, customer, dispatch]
        realised_by: [go, load, undock, to_van]
        parameters:
          - {name: from, type: module, description: "from"}

  - id: saw_1
    name: panel saw
    kind: saw
    description: A sliding table panel saw.
    position: {x: 4.0, y: 0.0}
    places: [{name: table}]
    state:
      - {name: blade, type: enum, values: [stopped, running], initial: stopped}
    handover: {expr: "blade == 'stopped'", text: "the blade is stopped"}
    material_limits:
      saw: [oak, birch_plywood, mdf]
    components:
      - id: saw_ctrl
        name: saw controller
        kind: controller
        functionalities:
          - name: blade_on
            description: start the saw blade
            message: "{module} has started the blade."
            preconditions:
              - {expr: "blade == 'stopped'", text: "the blade must be stopped"}
            effects:
              - {expr: "blade = 'running'"}
            duration_s: 3
          - name: saw
            description: saw the piece to the given length and width
            message: "{module} has sawn {workpiece} to {length_mm} x {width_mm} mm."
            parameters:
              - {name: length_mm, type: float, minimum: 50, maximum: 2400, default: 600, required: false, unit: mm, description: "the length"}
              - {name: width_mm, type: float, minimum: 20, maximum: 1200, default: 300, required: false, unit: mm, description: "the width"}
            preconditions:
              - {expr: "blade == 'running'", text: "the blade must run"}
              - {expr: "holds('table')", text: "a piece must be on the table"}
              - {expr: "wp.material in limits('saw')", text: "the material must be sawable"}
            effects:
              - {expr: "add_feature('cut_to_size')"}
            duration_s: 30
          - name: blade_off
            description: stop the saw blade
            message: "{module} has stopped the blade."
            preconditions:
              - {expr: "blade == 'running'", text: "the blade must run"}
            effects:
              - {expr: "blade = 'stopped'"}
            duration_s: 3
    skills:
      - id: SAW
        name: sawing
        description: saw the piece to size
        kind: process
        keywords: [saw, sawn, sawing, cut, cut to size, cut to length, trim]
        realised_by: [blade_on, saw, blade_off]
        adds_features: [cut_to_size]
        material_limit: saw

  - id: router_1
    name: CNC router
    kind: router
    description: A CNC router that routes edge profiles.
    position: {x: 6.0, y: 0.0}
    places: [{name: bed}]
    state:
      - {name: spindle, type: enum, values: ["off", "on"], initial: "off"}
    handover: {expr: "spindle == 'off'", text: "the spindle is stopped"}
    material_limits:
      route: [oak, mdf]
    components:
      - id: router_ctrl
        name: router controller
        kind: controller
        functionalities:
          - name: spindle_on
            description: start the router spindle
            message: "{module} has started the spindle at {rpm} rpm."
            parameters:
              - {name: rpm, type: int, minimum: 8000, maximum: 24000, default: 18000, required: false, unit: 1/min, description: "spindle speed"}
            preconditions:
              - {expr: "spindle == 'off'", text: "spindle must be off"}
            effects:
              - {expr: "spindle = 'on'"}
            duration_s: 3
          - name: route_profile
            description: route an edge profile along the piece
            message: "{module} has routed a {profile} profile {depth_mm} mm deep at {feed_m_min} m/min into {workpiece}."
            parameters:
              - {name: profile, type: enum, enum: [roundover, chamfer, ogee, cove], default: roundover, required: false, description: "the edge profile"}
              - {name: depth_mm, type: float, minimum: 1, maximum: 15, default: 6, required: false, unit: mm, description: "the profile depth"}
              - {name: feed_m_min, type: float, minimum: 1, maximum: 20, default: 5, required: false, unit: m/min, description: "the feed rate"}
            preconditions:
              - {expr: "spindle == 'on'", text: "spindle must run"}
              - {expr: "holds('bed')", text: "a piece must be on the bed"}
              - {expr: "wp.material in limits('route')", text: "plywood delaminates on the router"}
            effects:
              - {expr: "add_feature('routed')"}
            duration_s: 60
          - name: spindle_off
            description: stop the router spindle
            message: "{module} has stopped the spindle."
            preconditions:
              - {expr: "spindle == 'on'", text: "spindle must run"}
            effects:
              - {expr: "spindle = 'off'"}
            duration_s: 3
    skills:
      - id: RT
        name: routing
        description: route an edge profile
        kind: process
        keywords: [route, routed, routing, router, edge profile, profile, rounded edge]
        realised_by: [spindle_on, route_profile, spindle_off]
        adds_features: [routed]
        material_limit: route

  - id: sander_1
    name: wide belt sander
    kind: sander
    description: A wide belt sander.
    position: {x: 6.0, y: 3.0}
    places: [{name: belt}]
    material_limits:
      sand: [oak, birch_plywood, mdf]
    components:
      - id: sander_ctrl
        name: sander controller
        kind: controller
        functionalities:
          - name: sand
            description: sand the surface with the given grit
            message: "{module} has sanded {workpiece} with grit {grit} in {passes} passes."
            parameters:
              - {name: grit, type: enum, enum: [P80, P120, P180, P240], default: P120, required: false, description: "the abrasive grit"}
              - {name: passes, type: int, minimum: 1, maximum: 5, default: 1, required: false, description: "the number of passes"}
            preconditions:
              - {expr: "holds('belt')", text: "a piece must be on the belt"}
              - {expr: "wp.material in limits('sand')", text: "the material must be sandable"}
            effects:
              - {expr: "add_feature('sanded')"}
            duration_s: 40
    skills:
      - id: SD
        name: sanding
        description: sand the surface smooth
        kind: process
        keywords: [sand, sanded, sanding, smooth]
        realised_by: [sand]
        adds_features: [sanded]
        material_limit: sand

  - id: booth_1
    name: spray booth
    kind: painting
    description: A spray booth with a paint mixer and a drying tunnel.
    position: {x: 3.0, y: 5.0}
    places: [{name: rack}]
    state:
      - {name: colour, type: enum, values: [none, signal white, RAL 9010, matt_black, forest_green, clear lacquer], initial: none}
      - {name: wet, type: bool, initial: false}
    handover: {expr: "not wet", text: "the paint is dry"}
    material_limits:
      spray: [oak, birch_plywood, mdf]
    components:
      - id: booth_mixer
        name: paint mixer
        kind: mixer
        functionalities:
          - name: mix
            description: mix the given colour
            message: "{module} has mixed {colour}."
            parameters:
              - {name: colour, type: enum, enum: [signal white, RAL 9010, matt_black, forest_green, clear lacquer], default: signal white, required: false, description: "the colour"}
            effects:
              - {expr: "colour = colour"}
            duration_s: 15
      - id: booth_gun
        name: spray gun
        kind: spray gun
        functionalities:
          - name: spray
            description: spray the piece in the given number of coats
            message: "{module} has sprayed {workpiece} in {colour}, {coats} coats."
            parameters:
              - {name: coats, type: int, minimum: 1, maximum: 3, default: 2, required: false, description: "the number of coats"}
            preconditions:
              - {expr: "holds('rack')", text: "a piece must be on the rack"}
              - {expr: "colour != 'none'", text: "a colour must be mixed"}
              - {expr: "not wet", text: "the piece must be dry"}
              - {expr: "wp.material in limits('spray')", text: "the material must be paintable"}
            effects:
              - {expr: "add_feature('sprayed')"}
              - {expr: "wet = true"}
            duration_s: 45
          - name: dry
            description: dry the paint in the tunnel
            message: "{module} has dried {workpiece} for {duration_s} s."
            parameters:
              - {name: duration_s, type: int, minimum: 60, maximum: 1800, default: 300, required: false, unit: s, description: "drying time"}
            preconditions:
              - {expr: "wet", text: "there must be wet paint"}
            effects:
              - {expr: "wet = false"}
            duration_s: 300
            duration_param: duration_s
    skills:
      - id: SP
        name: spray painting
        description: spray paint the piece
        kind: process
        keywords: [paint, painted, spray, sprayed, lacquer, colour, color, finish]
        realised_by: [mix, spray, dry]
        adds_features: [sprayed]
        material_limit: spray

stock:
  - {id: oak-01, material: oak, shape: board, location: {module: raw_rack, place: R1}}
  - {id: oak-02, material: oak, shape: board, location: {module: raw_rack, place: R2}}
  - {id: ply-01, material: birch_plywood, shape: panel, location: {module: raw_rack, place: R3}}
  - {id: ply-02, material: birch_plywood, shape: panel, location: {module: raw_rack, place: R4}}
  - {id: mdf-01, material: mdf, shape: panel, location: {module: raw_rack, place: R5}}
  - {id: oak-s1, material: oak, shape: strip, location: {module: raw_rack, place: R6}}
  - {id: mdf-ret-1, material: mdf, shape: panel, features: [cut_to_size, sprayed], returned: true, location: {module: finished_shelf, place: F1}}
