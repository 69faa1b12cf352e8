# The reference plant: the matrix production laboratory of the paper (Xia et al., ETFA 2023).
# Six modules on a floor, one transport robot between them. Skill ids are the paper's.
# Expressions (preconditions, effects, handover) use the language of flexprod.model.expressions.
id: woodshop
name: Joinery finishing shop
description: >-
  A matrix modular production system: a storage, an inspection, a CNC machine, a painting and
  a laser machine module placed on a floor, and a transport robot that carries workpieces
  between them.

materials:
  - {name: oak, synonyms: [oak, oaken]}
  - {name: pine, synonyms: [pine]}
  - {name: acrylic, synonyms: [acrylic, perspex, plexiglass]}
shapes: [board, panel, nameplate]

features:
  - {name: drilled, description: "a hole has been drilled into the workpiece"}
  - {name: milled, description: "the workpiece has been milled to a contour (e.g. a nameplate)"}
  - {name: polished, description: "the surface has been polished"}
  - {name: coated, description: "the workpiece has been coated with paint"}
  - {name: painted_pattern, description: "a pattern or logo has been printed with paint"}
  - {name: engraved_pattern, description: "a pattern or logo has been engraved with a laser"}
checks:
  - {name: raw_material_checked, description: "the raw material has been checked"}
  - {name: faulty_checked, description: "a returned, faulty product has been checked"}
  - {name: quality_tested, description: "the quality of the product has been tested"}

rules:
  - id: R1
    kind: starts_with
    text: A production process begins with retrieving a workpiece from the storage module.
    params: {kinds: [retrieve]}
  - id: R1b
    kind: ends_with
    text: >-
      A production process ends with storing the workpiece in the storage module, or with
      leaving the production area when the task asks to send the product out.
    params: {kinds: [store, ship]}
  - id: R2
    kind: transport_between_modules
    text: >-
      Consecutive steps on different modules need a transport step between them; steps on the
      same module need none. A transport step is not a production step.
  - id: R3
    kind: check_before_processing
    text: Raw material (never processed) is checked (I1) before its first processing step.
    params: {check: raw_material_checked, when: "not wp.returned and len(wp.features) == 0"}
  - id: R4
    kind: check_before_processing
    text: A returned product is checked for faults (I2) before it is reprocessed.
    params: {check: faulty_checked, when: "wp.returned"}
  - id: R5
    kind: check_after_processing
    text: Every product passes the quality test (I3) after its last processing step and before it is stored or shipped.
    params: {check: quality_tested}
  - id: R6
    kind: order
    text: Painting (coating, printing with paint) comes after every CNC and laser step.
    params:
      first: [drilled, milled, polished, engraved_pattern]
      then: [coated, painted_pattern]
  - id: R7
    kind: only_necessary
    text: A production process contains only the steps that are necessary for the task.

modules:
  # ------------------------------------------------------------------ storage
  - id: store_w
    name: storage module
    kind: storage
    description: A shelf storage with sixteen slots and a handover port for the transport robot.
    position: {x: 0.0, y: 0.0}
    places:
      - {name: port, description: "the handover port where the robot docks"}
      - {name: A1}
      - {name: A2}
      - {name: A3}
      - {name: A4}
      - {name: A5}
      - {name: A6}
      - {name: A7}
      - {name: A8}
      - {name: B1}
      - {name: B2}
      - {name: B3}
      - {name: B4}
      - {name: B5}
      - {name: B6}
      - {name: B7}
      - {name: B8}
    state:
      - {name: gripper, type: enum, values: [idle, busy], initial: idle, description: "the storage gripper"}
    technical_data: {slots: 16, max_workpiece_mass_kg: 2.0}
    nameplate: {product_designation: Shelf storage SR-8, serial_number: ST-0001, year_of_construction: "2019"}
    documentation:
      - {title: Operating manual storage module, description: "slots, handover, safety"}
    software: {name: storage-control, version: "2.3.1"}
    components:
      - id: storage_gripper_001
        name: storage gripper
        kind: gripper
        description: Moves workpieces between the slots and the handover port.
        functionalities:
          - name: retrieve
            description: move the workpiece in the given slot to the handover port
            message: "{module} has retrieved {workpiece} from slot {slot}."
            parameters:
              - {name: slot, type: enum, enum: [A1, A2, A3, A4, A5, A6, A7, A8, B1, B2, B3, B4, B5, B6, B7, B8], description: "the slot to take the workpiece from"}
            preconditions:
              - {expr: "holds(slot)", text: "the slot must hold a workpiece"}
              - {expr: "free('port')", text: "the handover port must be empty"}
            effects:
              - {expr: "move(slot, 'port')", text: "the workpiece is at the handover port"}
            duration_s: 8
          - name: store
            description: move the workpiece at the handover port into the given free slot
            message: "{module} has stored {workpiece} in slot {slot}."
            parameters:
              - {name: slot, type: enum, enum: [A1, A2, A3, A4, A5, A6, A7, A8, B1, B2, B3, B4, B5, B6, B7, B8], description: "the free slot to put the workpiece into"}
            preconditions:
              - {expr: "holds('port')", text: "the handover port must hold a workpiece"}
              - {expr: "free(slot)", text: "the slot must be empty"}
            effects:
              - {expr: "move('port', slot)", text: "the workpiece is stored in the slot"}
            duration_s: 8
    skills:
      - id: S1
        name: retrieve a workpiece
        description: retrieve a workpiece from the storage and put it at the handover port
        kind: retrieve
        keywords: [retrieve, take out, fetch, get]
        realised_by: [retrieve]
        parameters:
          - {name: workpiece, type: workpiece, description: "the id of the workpiece to retrieve"}
      - id: S2
        name: store a workpiece
        description: store the workpiece from the handover port in a free slot
        kind: store
        keywords: [store, put away, stock, keep]
        realised_by: [store]
        parameters:
          - {name: workpiece, type: workpiece, description: "the id of the workpiece to store"}

  # ------------------------------------------------------------------ inspection
  - id: check_w
    name: inspection module
    kind: inspection
    description: A camera and probe station that checks materials and tests the quality of products.
    position: {x: 3.0, y: 0.0}
    places: [{name: port, description: "the inspection table"}]
    state:
      - {name: last_check, type: enum, values: [none, raw_material, faulty_material, quality], initial: none, description: "what was checked last"}
      - {name: camera, type: enum, values: [standby, active], initial: standby}
    technical_data: {camera_resolution_mp: 12, probe_accuracy_mm: 0.01}
    material_limits:
      inspect: [oak, pine, acrylic]
    nameplate: {product_designation: Vision inspection cell VI-2, serial_number: IN-0001, year_of_construction: "2020"}
    documentation:
      - {title: Inspection procedures, description: "raw material, fault and quality checks"}
    software: {name: inspection-suite, version: "1.8.0"}
    components:
      - id: inspection_camera_001
        name: inspection camera
        kind: camera
        description: Camera and probe that measure the workpiece on the inspection table.
        functionalities:
          - name: check_raw_material
            description: check that the raw material on the table is suitable for production
            message: "{module} has checked the raw material of {workpiece}."
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be on the inspection table"}
              - {expr: "wp.material in limits('inspect')", text: "the material must be one the inspection supports"}
            effects:
              - {expr: "add_check('raw_material_checked')"}
              - {expr: "last_check = 'raw_material'"}
            duration_s: 15
          - name: check_faulty_material
            description: check a returned, faulty product for its faults before it is reprocessed
            message: "{module} has checked the faulty material of {workpiece}."
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be on the inspection table"}
              - {expr: "wp.returned", text: "the workpiece must be a returned product"}
            effects:
              - {expr: "add_check('faulty_checked')"}
              - {expr: "last_check = 'faulty_material'"}
            duration_s: 20
          - name: test_quality
            description: test the quality of the product so that it meets the specification
            message: "{module} has tested the quality of {workpiece} (tolerance {tolerance_mm} mm)."
            parameters:
              - {name: tolerance_mm, type: float, minimum: 0.01, maximum: 1.0, default: 0.1, unit: mm, required: false, description: "the allowed deviation"}
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be on the inspection table"}
            effects:
              - {expr: "add_check('quality_tested')"}
              - {expr: "last_check = 'quality'"}
            duration_s: 25
    skills:
      - id: I1
        name: check the raw material
        description: check the raw material to make sure it is suitable for production
        kind: check
        keywords: [raw material, incoming inspection]
        realised_by: [check_raw_material]
        preconditions:
          - {expr: "not wp.returned and len(wp.features) == 0", text: "only raw material (never processed) is checked this way"}
        adds_checks: [raw_material_checked]
        material_limit: inspect
      - id: I2
        name: check the faulty material
        description: check a returned, faulty product before it is reprocessed
        kind: check
        keywords: [returned, faulty, complaint, defect]
        realised_by: [check_faulty_material]
        preconditions:
          - {expr: "wp.returned", text: "only returned products are checked for faults"}
        adds_checks: [faulty_checked]
      - id: I3
        name: test the quality
        description: test the quality of the material to ensure the final product meets the desired specifications
        kind: check
        keywords: [quality, test, final inspection]
        realised_by: [test_quality]
        adds_checks: [quality_tested]

  # ------------------------------------------------------------------ robot
  - id: cart_w
    name: transport robot Robotino_7
    kind: transport
    description: A mobile robot (Festo Robotino) that docks at modules and carries one workpiece on its tray.
    position: {x: 1.5, y: -1.5}
    places: [{name: tray, description: "the robot's load tray"}]
    state:
      - {name: location, type: module, values: [home, exit], initial: store_w, description: "where the robot is"}
      - {name: docked, type: bool, initial: false, description: "whether the robot is docked to the module at its location"}
    technical_data: {speed_m_s: 0.5, payload_kg: 4.0, battery_capacity_wh: 240}
    nameplate: {manufacturer: Festo Didactic, product_designation: Robotino 3, serial_number: RB-0007, year_of_construction: "2018"}
    documentation:
      - {title: Robotino manual, description: "docking, loading, safety"}
    software: {name: robotino-fleet, version: "4.1.0"}
    components:
      - id: functionality_handler_001
        name: functionality handler
        kind: logical
        description: A logical component that controls the actions of the transport robot.
        functionalities:
          - name: move_dock
            description: move the transport robot to a module and dock it to the module
            message: "{module} has docked with {target}."
            parameters:
              - {name: target, type: module, description: "the module to move to and dock with"}
            preconditions:
              - {expr: "not docked", text: "the robot must not be docked"}
              - {expr: "kind(target) != 'transport'", text: "the target must be a production module, not a robot"}
            effects:
              - {expr: "location = target", text: "the robot is at the target module"}
              - {expr: "docked = true", text: "the robot is docked"}
            duration_s: 6
            travel_to: target
          - name: load
            description: take a workpiece from the module the robot is docked to and load it onto the robot
            message: "{module} has loaded {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "the robot must be docked to a module"}
              - {expr: "free('tray')", text: "the robot must not carry a workpiece"}
              - {expr: "holds_at(location)", text: "the module the robot is docked to must hold a workpiece"}
              - {expr: "ready(location)", text: "the module must be ready to hand the workpiece over"}
            effects:
              - {expr: "move(at(location), 'tray')", text: "the workpiece is on the robot"}
            duration_s: 5
          - name: unload
            description: unload the workpiece from the robot and give it to the module the robot is docked to
            message: "{module} has unloaded {workpiece} at {location}."
            preconditions:
              - {expr: "docked", text: "the robot must be docked to a module"}
              - {expr: "holds('tray')", text: "the robot must carry a workpiece"}
              - {expr: "free_at(location)", text: "the module must have room for the workpiece"}
              - {expr: "ready(location)", text: "the module must be ready to take the workpiece"}
            effects:
              - {expr: "move('tray', at(location))", text: "the workpiece is at the module"}
            duration_s: 5
          - name: undock
            description: detach the transport robot from the module it is docked to
            message: "{module} has undocked from {location}."
            preconditions:
              - {expr: "docked", text: "the robot must be docked to a module"}
            effects:
              - {expr: "docked = false", text: "the robot is free to move"}
            duration_s: 2
          - name: leave_area
            description: drive the robot with its workpiece out of the production area and hand the product over for shipping
            message: "{module} has left the production area with {workpiece}."
            preconditions:
              - {expr: "not docked", text: "the robot must not be docked"}
              - {expr: "holds('tray')", text: "the robot must carry the product"}
            effects:
              - {expr: "move('tray', outside())", text: "the product has left the production area"}
              - {expr: "location = 'exit'", text: "the robot is at the exit"}
            duration_s: 20
    skills:
      - id: T1
        name: transport a workpiece
        description: transport a workpiece between two modules
        kind: transport
        keywords: [transport, move, carry, bring]
        realised_by: [move_dock, load, undock, unload]
        parameters:
          - {name: from, type: module, description: "the module to take the workpiece from"}
          - {name: to, type: module, description: "the module to bring the workpiece to"}
      - id: T2
        name: leave the production area
        description: carry the product out of the production area (ship it to the customer)
        kind: ship
        keywords: [ship, send, deliver, dispatch, customer, out of the production area, leave the production area]
        realised_by: [move_dock, load, undock, leave_area]
        parameters:
          - {name: from, type: module, description: "the module to take the product from"}

  # ------------------------------------------------------------------ CNC
  - id: router_w
    name: CNC machine module
    kind: cnc
    description: A three-axis CNC machining centre with a tool changer, a clamping fixture and a door.
    position: {x: 6.0, y: 0.0}
    places: [{name: port, description: "the clamping fixture"}]
    state:
      - {name: door, type: enum, values: [open, closed], initial: open, description: "the machine door"}
      - {name: clamped, type: bool, initial: false, description: "whether the workpiece is clamped"}
      - {name: tool, type: enum, values: [none, drill, mill, polish], initial: none, description: "the tool in the spindle"}
      - {name: spindle, type: enum, values: ["off", "on"], initial: "off", description: "the spindle motor"}
    handover: {expr: "door == 'open' and not clamped and spindle == 'off'", text: "the door is open and the workpiece unclamped"}
    material_limits:
      drill: [oak, pine, acrylic]
      mill: [oak, pine, acrylic]
      polish: [oak]
    technical_data: {axes: 3, max_spindle_rpm: 12000, work_area_mm: "400 x 300 x 200", tools: [drill, mill, polish]}
    nameplate: {manufacturer: EMCO, product_designation: Concept Mill 105, serial_number: CNC-0001, year_of_construction: "2017"}
    documentation:
      - {title: CNC operating manual, description: "programs, tools, safety"}
      - {title: Tool list, description: "drill 6 mm, end mill 10 mm, polishing pad"}
    software: {name: sinumerik-bridge, version: "5.0.2"}
    components:
      - id: cnc_fixture_001
        name: clamping fixture
        kind: fixture
        description: Pneumatic fixture that clamps the workpiece.
        functionalities:
          - name: clamp
            description: clamp the workpiece in the fixture
            message: "{module} has clamped {workpiece}."
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be in the fixture"}
              - {expr: "not clamped", text: "the workpiece must not be clamped already"}
            effects:
              - {expr: "clamped = true"}
            duration_s: 2
          - name: unclamp
            description: release the workpiece from the fixture
            message: "{module} has released {workpiece}."
            preconditions:
              - {expr: "clamped", text: "the workpiece must be clamped"}
              - {expr: "spindle == 'off'", text: "the spindle must be stopped"}
            effects:
              - {expr: "clamped = false"}
            duration_s: 2
      - id: cnc_door_001
        name: machine door
        kind: door
        description: The safety door of the machining area.
        functionalities:
          - name: close_door
            description: close the machine door
            message: "{module} has closed its door."
            preconditions:
              - {expr: "door == 'open'", text: "the door must be open"}
            effects:
              - {expr: "door = 'closed'"}
            duration_s: 3
          - name: open_door
            description: open the machine door
            message: "{module} has opened its door."
            preconditions:
              - {expr: "door == 'closed'", text: "the door must be closed"}
              - {expr: "spindle == 'off'", text: "the spindle must be stopped"}
            effects:
              - {expr: "door = 'open'"}
            duration_s: 3
      - id: cnc_spindle_001
        name: spindle and tool changer
        kind: spindle
        description: The main spindle with an automatic tool changer.
        functionalities:
          - name: select_tool
            description: change the tool in the spindle
            message: "{module} has changed to the {tool} tool."
            parameters:
              - {name: tool, type: enum, enum: [drill, mill, polish], description: "the tool to put into the spindle"}
            preconditions:
              - {expr: "spindle == 'off'", text: "the spindle must be stopped"}
            effects:
              - {expr: "tool = tool"}
            duration_s: 6
          - name: start_spindle
            description: start the spindle at the given speed
            message: "{module} has started the spindle at {rpm} rpm."
            parameters:
              - {name: rpm, type: int, minimum: 500, maximum: 24000, default: 18000, required: false, unit: 1/min, description: "the spindle speed"}
            preconditions:
              - {expr: "spindle == 'off'", text: "the spindle must be stopped"}
              - {expr: "door == 'closed'", text: "the door must be closed"}
              - {expr: "clamped", text: "the workpiece must be clamped"}
              - {expr: "tool != 'none'", text: "a tool must be selected"}
            effects:
              - {expr: "spindle = 'on'"}
            duration_s: 3
          - name: stop_spindle
            description: stop the spindle
            message: "{module} has stopped the spindle."
            preconditions:
              - {expr: "spindle == 'on'", text: "the spindle must be running"}
            effects:
              - {expr: "spindle = 'off'"}
            duration_s: 3
      - id: cnc_controller_001
        name: CNC controller
        kind: controller
        description: Runs the machining programs.
        functionalities:
          - name: drill
            description: drill a hole into the clamped workpiece
            message: "{module} has drilled a hole of {diameter_mm} mm, {depth_mm} mm deep, into {workpiece}."
            parameters:
              - {name: diameter_mm, type: float, minimum: 2, maximum: 10, default: 4, required: false, unit: mm, description: "the hole diameter"}
              - {name: depth_mm, type: float, minimum: 0.5, maximum: 50, default: 5, required: false, unit: mm, description: "the hole depth"}
            preconditions:
              - {expr: "spindle == 'on'", text: "the spindle must be running"}
              - {expr: "tool == 'drill'", text: "the drill must be selected"}
              - {expr: "wp.material in limits('drill')", text: "the material must be one that can be drilled"}
            effects:
              - {expr: "add_feature('drilled')"}
            duration_s: 40
          - name: mill
            description: mill the clamped workpiece to a contour (for example a nameplate)
            message: "{module} has milled {workpiece} {depth_mm} mm deep."
            parameters:
              - {name: depth_mm, type: float, minimum: 0.1, maximum: 20, default: 2, required: false, unit: mm, description: "the milling depth"}
            preconditions:
              - {expr: "spindle == 'on'", text: "the spindle must be running"}
              - {expr: "tool == 'mill'", text: "the mill must be selected"}
              - {expr: "wp.material in limits('mill')", text: "the material must be one that can be milled"}
            effects:
              - {expr: "add_feature('milled')"}
            duration_s: 90
          - name: polish
            description: polish the surface of the clamped workpiece
            message: "{module} has polished {workpiece} in {passes} passes."
            parameters:
              - {name: passes, type: int, minimum: 1, maximum: 10, default: 2, required: false, description: "the number of polishing passes"}
            preconditions:
              - {expr: "spindle == 'on'", text: "the spindle must be running"}
              - {expr: "tool == 'polish'", text: "the polishing pad must be selected"}
              - {expr: "wp.material in limits('polish')", text: "only steel and aluminium can be polished"}
            effects:
              - {expr: "add_feature('polished')"}
            duration_s: 60
    skills:
      - id: M1
        name: drilling
        description: drill a hole into the workpiece
        kind: process
        keywords: [hole, holes, drill, drilled, drilling, bore, bored, perforate]
        realised_by: [clamp, close_door, select_tool, start_spindle, drill, stop_spindle, open_door, unclamp]
        adds_features: [drilled]
        material_limit: drill
      - id: M2
        name: milling
        description: mill the workpiece to a contour, for example to make a nameplate
        kind: process
        keywords: [mill, milled, milling, nameplate, name plate, contour, pocket, groove, cut out]
        realised_by: [clamp, close_door, select_tool, start_spindle, mill, stop_spindle, open_door, unclamp]
        adds_features: [milled]
        material_limit: mill
      - id: M3
        name: polishing
        description: polish the surface of the workpiece
        kind: process
        keywords: [polish, polished, polishing, shiny, smooth, glossy, buff]
        realised_by: [clamp, close_door, select_tool, start_spindle, polish, stop_spindle, open_door, unclamp]
        adds_features: [polished]
        material_limit: polish

  # ------------------------------------------------------------------ painting
  - id: spray_w
    name: painting module
    kind: painting
    description: A painting cell with a spray gun for coating and an inkjet head for printing patterns, and a dryer.
    position: {x: 6.0, y: 4.0}
    places: [{name: port, description: "the painting table"}]
    state:
      - {name: color, type: enum, values: [none, orange, purple, teal, walnut_stain], initial: none, description: "the loaded paint colour"}
      - {name: wet, type: bool, initial: false, description: "whether the paint on the workpiece is still wet"}
    handover: {expr: "not wet", text: "the paint is dry"}
    material_limits:
      paint: [oak, pine, acrylic]
    technical_data: {max_coat_thickness_um: 200, colors: [orange, purple, teal, walnut_stain], print_resolution_dpi: 600}
    nameplate: {product_designation: Paint cell PC-1, serial_number: PT-0001, year_of_construction: "2021"}
    documentation:
      - {title: Painting cell manual, description: "colours, drying times"}
    software: {name: paint-control, version: "3.2.0"}
    components:
      - id: paint_supply_001
        name: paint supply
        kind: paint supply
        description: Loads a paint colour into the spray gun and the print head.
        functionalities:
          - name: select_color
            description: load a paint colour
            message: "{module} has loaded {color} paint."
            parameters:
              - {name: color, type: enum, enum: [orange, purple, teal, walnut_stain], default: orange, required: false, description: "the colour to load"}
            preconditions: []
            effects:
              - {expr: "color = color"}
            duration_s: 10
      - id: spray_gun_001
        name: spray gun
        kind: spray gun
        description: Coats the whole workpiece.
        functionalities:
          - name: coat
            description: coat the workpiece on the table with the loaded colour
            message: "{module} has coated {workpiece} in {color}, {thickness_um} um thick."
            parameters:
              - {name: thickness_um, type: int, minimum: 10, maximum: 200, default: 50, required: false, unit: um, description: "the coat thickness"}
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be on the painting table"}
              - {expr: "color != 'none'", text: "a colour must be loaded"}
              - {expr: "not wet", text: "the workpiece must be dry"}
              - {expr: "wp.material in limits('paint')", text: "the material must be paintable"}
            effects:
              - {expr: "add_feature('coated')"}
              - {expr: "wet = true"}
            duration_s: 45
      - id: print_head_001
        name: inkjet print head
        kind: print head
        description: Prints a pattern or logo with paint.
        functionalities:
          - name: print_pattern
            description: print a pattern (for example a logo) on the surface with paint
            message: "{module} has printed the pattern {pattern} on {workpiece} in {color}."
            parameters:
              - {name: pattern, type: str, default: logo, required: false, description: "the name of the pattern to print"}
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be on the painting table"}
              - {expr: "color != 'none'", text: "a colour must be loaded"}
              - {expr: "not wet", text: "the workpiece must be dry"}
              - {expr: "wp.material in limits('paint')", text: "the material must be paintable"}
            effects:
              - {expr: "add_feature('painted_pattern')"}
              - {expr: "wet = true"}
            duration_s: 30
      - id: dryer_001
        name: dryer
        kind: dryer
        description: Dries the paint with infrared light.
        functionalities:
          - name: dry
            description: dry the paint on the workpiece
            message: "{module} has dried the paint on {workpiece} for {duration_s} s."
            parameters:
              - {name: duration_s, type: int, minimum: 10, maximum: 600, default: 60, required: false, unit: s, description: "drying time"}
            preconditions:
              - {expr: "wet", text: "there must be wet paint to dry"}
            effects:
              - {expr: "wet = false"}
            duration_s: 60
            duration_param: duration_s
    skills:
      - id: P1
        name: coat the material
        description: coat the whole workpiece with paint
        kind: process
        keywords: [coat, coated, coating, painted, paint, lacquer, colour, color, varnish, spray]
        realised_by: [select_color, coat, dry]
        adds_features: [coated]
        material_limit: paint
      - id: P2
        name: print a pattern on the surface with paint
        description: print a pattern such as a logo on the surface with paint
        kind: process
        keywords: [painted logo, painted pattern, print, printed, logo, pattern, paint, painted, ink, emblem, picture]
        realised_by: [select_color, print_pattern, dry]
        adds_features: [painted_pattern]
        material_limit: paint

  # ------------------------------------------------------------------ laser
  - id: laser_w
    name: laser machine module
    kind: laser
    description: A laser engraving machine with an adjustable focus head.
    position: {x: 3.0, y: 4.0}
    places: [{name: port, description: "the laser bed"}]
    state:
      - {name: focused, type: bool, initial: false, description: "whether the laser head is focused on a workpiece"}
    handover: {expr: "not focused", text: "the laser head is parked"}
    material_limits:
      engrave: [oak, pine]
    technical_data: {laser_power_w: 40, wavelength_nm: 1064, bed_mm: "300 x 200"}
    nameplate: {manufacturer: Trotec, product_designation: Speedy 100, serial_number: LS-0001, year_of_construction: "2020"}
    documentation:
      - {title: Laser safety manual, description: "class 4 laser, materials"}
    software: {name: laser-job-control, version: "2.0.4"}
    components:
      - id: laser_head_001
        name: laser head
        kind: laser head
        description: Focuses and fires the laser beam.
        functionalities:
          - name: focus
            description: focus the laser head on the workpiece on the bed
            message: "{module} has focused the laser on {workpiece}."
            parameters:
              - {name: height_mm, type: float, minimum: 0, maximum: 50, default: 3, required: false, unit: mm, description: "the workpiece thickness"}
            preconditions:
              - {expr: "holds('port')", text: "a workpiece must be on the laser bed"}
              - {expr: "not focused", text: "the head must not be focused already"}
            effects:
              - {expr: "focused = true"}
            duration_s: 4
          - name: engrave
            description: engrave (print) a pattern such as a logo into the surface with the laser
            message: "{module} has engraved the pattern {pattern} into {workpiece} at {power_pct} % power."
            parameters:
              - {name: pattern, type: str, default: logo, required: false, description: "the name of the pattern to engrave"}
              - {name: power_pct, type: int, minimum: 5, maximum: 100, default: 60, required: false, unit: "%", description: "the laser power"}
            preconditions:
              - {expr: "focused", text: "the laser head must be focused"}
              - {expr: "wp.material in limits('engrave')", text: "plastic cannot be engraved with this laser"}
            effects:
              - {expr: "add_feature('engraved_pattern')"}
            duration_s: 50
          - name: park_head
            description: move the laser head to its parking position so the workpiece can be taken
            message: "{module} has parked the laser head."
            preconditions:
              - {expr: "focused", text: "the head must be focused"}
            effects:
              - {expr: "focused = false"}
            duration_s: 3
    skills:
      - id: L1
        name: print a pattern on the surface with laser
        description: engrave a pattern such as a logo into the surface with the laser
        kind: process
        keywords: [engrave, engraved, engraving, laser, lasered, etch, etched, burn, logo, pattern, mark, marking]
        realised_by: [focus, engrave, park_head]
        adds_features: [engraved_pattern]
        material_limit: engrave

stock:
  - {id: oak-1, material: oak, shape: board, location: {module: store_w, place: A1}}
  - {id: oak-2, material: oak, shape: board, location: {module: store_w, place: A2}}
  - {id: pine-1, material: pine, shape: board, location: {module: store_w, place: A3}}
  - {id: pine-2, material: pine, shape: panel, location: {module: store_w, place: A4}}
  - {id: acr-1, material: acrylic, shape: panel, location: {module: store_w, place: A5}}
  - {id: oak-ret-1, material: oak, shape: nameplate, features: [milled, coated], returned: true, location: {module: store_w, place: B1}}
