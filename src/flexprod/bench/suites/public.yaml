# The public benchmark suite of flexprod (the reference plant, src/flexprod/plants/ias_lab.yaml).
# Format: flexprod.bench.suite. min_steps follows DESIGN.md §2: S1 T1 I1 (I2 for a returned
# product) T1 <processing, grouped per module, painting last> T1 I3 T1 S2; same-module steps
# need no transport between them; shipping ends with ... T1 I3 T2 (one step fewer).
# Tags: paper, single-feature, multi-feature (two-features, three-features), same-module,
# ordering (rule 6), returned, shipping, infeasible (material-limit, out-of-stock, unknown),
# paraphrase, distractor, open (the material or the method is left open), material-<name>.

- id: paper-hole
  task: produce a steel sheet with a hole
  expect:
    outcome: done
    material: steel
    features: [drilled]
    min_steps: 9
  tags: [paper, single-feature]

- id: paper-nameplate-logo
  task: produce a steel nameplate and there should be a painted logo.
  expect:
    outcome: done
    material: steel
    features: [milled, painted_pattern]
    min_steps: 11
  tags: [paper, multi-feature, ordering]

- id: paper-returned-nameplate
  task: the customer returned a wood nameplate and said there should be a painted customer logo on the
    backside. The wood nameplate is now in the storage module.
  setup:
    workpieces:
    - id: wp-returned-1
      material: wood
      shape: nameplate
      location: storage_1
      features: [milled]
      returned: true
  expect:
    outcome: done
    material: wood
    features: [milled, painted_pattern]
    min_steps: 9
  tags: [paper, returned]

- id: single-drill-aluminium
  task: drill a hole into an aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features: [drilled]
    min_steps: 9
  tags: [single-feature, material-aluminium]

- id: single-drill-wood
  task: drill a hole into a wooden sheet
  expect:
    outcome: done
    material: wood
    features: [drilled]
    min_steps: 9
  tags: [single-feature, material-wood]

- id: single-drill-plastic
  task: drill a hole into a plastic sheet
  expect:
    outcome: done
    material: plastic
    features: [drilled]
    min_steps: 9
  tags: [single-feature, material-plastic]

- id: single-mill-steel
  task: mill a contour into a steel sheet
  expect:
    outcome: done
    material: steel
    features: [milled]
    min_steps: 9
  tags: [single-feature, material-steel]

- id: single-mill-aluminium
  task: mill a contour into an aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features: [milled]
    min_steps: 9
  tags: [single-feature, material-aluminium]

- id: single-mill-wood
  task: mill a contour into a wooden sheet
  expect:
    outcome: done
    material: wood
    features: [milled]
    min_steps: 9
  tags: [single-feature, material-wood]

- id: single-mill-plastic
  task: mill a contour into a plastic sheet
  expect:
    outcome: done
    material: plastic
    features: [milled]
    min_steps: 9
  tags: [single-feature, material-plastic]

- id: single-polish-steel
  task: produce a polished steel sheet
  expect:
    outcome: done
    material: steel
    features: [polished]
    min_steps: 9
  tags: [single-feature, material-steel]

- id: single-polish-aluminium
  task: produce a polished aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features: [polished]
    min_steps: 9
  tags: [single-feature, material-aluminium]

- id: single-coat-steel
  task: coat a steel sheet with paint
  expect:
    outcome: done
    material: steel
    features: [coated]
    min_steps: 9
  tags: [single-feature, material-steel]

- id: single-coat-aluminium
  task: coat an aluminium sheet with paint
  expect:
    outcome: done
    material: aluminium
    features: [coated]
    min_steps: 9
  tags: [single-feature, material-aluminium]

- id: single-coat-wood
  task: coat a wooden sheet with paint
  expect:
    outcome: done
    material: wood
    features: [coated]
    min_steps: 9
  tags: [single-feature, material-wood]

- id: single-coat-plastic
  task: coat a plastic sheet with paint
  expect:
    outcome: done
    material: plastic
    features: [coated]
    min_steps: 9
  tags: [single-feature, material-plastic]

- id: single-painted-logo-steel
  task: print a logo on a steel sheet with paint
  expect:
    outcome: done
    material: steel
    features: [painted_pattern]
    min_steps: 9
  tags: [single-feature, material-steel]

- id: single-painted-logo-aluminium
  task: print a logo on an aluminium sheet with paint
  expect:
    outcome: done
    material: aluminium
    features: [painted_pattern]
    min_steps: 9
  tags: [single-feature, material-aluminium]

- id: single-painted-logo-wood
  task: print a logo on a wooden sheet with paint
  expect:
    outcome: done
    material: wood
    features: [painted_pattern]
    min_steps: 9
  tags: [single-feature, material-wood]

- id: single-painted-logo-plastic
  task: print a logo on a plastic sheet with paint
  expect:
    outcome: done
    material: plastic
    features: [painted_pattern]
    min_steps: 9
  tags: [single-feature, material-plastic]

- id: single-engrave-steel
  task: engrave a logo into a steel sheet with the laser
  expect:
    outcome: done
    material: steel
    features: [engraved_pattern]
    min_steps: 9
  tags: [single-feature, material-steel]

- id: single-engrave-aluminium
  task: engrave a logo into an aluminium sheet with the laser
  expect:
    outcome: done
    material: aluminium
    features: [engraved_pattern]
    min_steps: 9
  tags: [single-feature, material-aluminium]

- id: single-engrave-wood
  task: engrave a logo into a wooden sheet with the laser
  expect:
    outcome: done
    material: wood
    features: [engraved_pattern]
    min_steps: 9
  tags: [single-feature, material-wood]

- id: two-nameplate-hole-steel
  task: produce a steel nameplate with a hole
  expect:
    outcome: done
    material: steel
    features: [drilled, milled]
    min_steps: 10
  tags: [multi-feature, two-features, same-module]

- id: two-nameplate-hole-alu
  task: make an aluminium nameplate with a hole in it
  expect:
    outcome: done
    material: aluminium
    features: [drilled, milled]
    min_steps: 10
  tags: [multi-feature, two-features, same-module]

- id: two-drill-polish-steel
  task: drill a hole into a steel sheet and polish it
  expect:
    outcome: done
    material: steel
    features: [drilled, polished]
    min_steps: 10
  tags: [multi-feature, two-features, same-module]

- id: two-mill-polish-alu
  task: mill an aluminium sheet and then polish it
  expect:
    outcome: done
    material: aluminium
    features: [milled, polished]
    min_steps: 10
  tags: [multi-feature, two-features, same-module]

- id: two-hole-coat-wood
  task: produce a wooden sheet with a hole and coat it with paint
  expect:
    outcome: done
    material: wood
    features: [coated, drilled]
    min_steps: 11
  tags: [multi-feature, two-features, ordering]

- id: two-nameplate-painted-plastic
  task: produce a plastic nameplate with a painted logo
  expect:
    outcome: done
    material: plastic
    features: [milled, painted_pattern]
    min_steps: 11
  tags: [multi-feature, two-features, ordering]

- id: two-hole-engrave-steel
  task: drill a hole into a steel sheet and engrave a logo into it with the laser
  expect:
    outcome: done
    material: steel
    features: [drilled, engraved_pattern]
    min_steps: 11
  tags: [multi-feature, two-features]

- id: two-engrave-coat-alu
  task: engrave a pattern into an aluminium sheet with the laser and then coat it with paint
  expect:
    outcome: done
    material: aluminium
    features: [coated, engraved_pattern]
    min_steps: 11
  tags: [multi-feature, two-features, ordering]

- id: two-coat-print-plastic
  task: coat a plastic sheet and print a logo on it with paint
  expect:
    outcome: done
    material: plastic
    features: [coated, painted_pattern]
    min_steps: 10
  tags: [multi-feature, two-features, same-module]

- id: two-polish-engrave-steel
  task: polish a steel sheet and engrave a logo into it with the laser
  expect:
    outcome: done
    material: steel
    features: [engraved_pattern, polished]
    min_steps: 11
  tags: [multi-feature, two-features]

- id: two-nameplate-engrave-wood
  task: make a wooden nameplate with a logo engraved by the laser
  expect:
    outcome: done
    material: wood
    features: [engraved_pattern, milled]
    min_steps: 11
  tags: [multi-feature, two-features]

- id: two-paint-first-then-drill-plastic
  task: print a logo on a plastic sheet with paint and then drill a hole into it
  expect:
    outcome: done
    material: plastic
    features: [drilled, painted_pattern]
    min_steps: 11
  tags: [multi-feature, two-features, ordering]

- id: two-coat-first-then-drill-alu
  task: coat an aluminium sheet with paint and drill a hole into it
  expect:
    outcome: done
    material: aluminium
    features: [coated, drilled]
    min_steps: 11
  tags: [multi-feature, two-features, ordering]

- id: three-nameplate-hole-logo-steel
  task: produce a steel nameplate with a hole and a painted logo
  expect:
    outcome: done
    material: steel
    features: [drilled, milled, painted_pattern]
    min_steps: 12
  tags: [multi-feature, three-features, ordering]

- id: three-cnc-only-alu
  task: mill an aluminium sheet, drill a hole into it and polish it
  expect:
    outcome: done
    material: aluminium
    features: [drilled, milled, polished]
    min_steps: 11
  tags: [multi-feature, three-features, same-module]

- id: three-hole-engrave-coat-steel
  task: drill a hole into a steel sheet, engrave a logo into it with the laser and coat it with paint
  expect:
    outcome: done
    material: steel
    features: [coated, drilled, engraved_pattern]
    min_steps: 13
  tags: [multi-feature, three-features, ordering]

- id: three-nameplate-engrave-print-wood
  task: make a wooden nameplate, engrave a pattern into it with the laser and print a logo on it with
    paint
  expect:
    outcome: done
    material: wood
    features: [engraved_pattern, milled, painted_pattern]
    min_steps: 13
  tags: [multi-feature, three-features, ordering]

- id: three-polish-hole-coat-steel
  task: polish a steel sheet, drill a hole into it and coat it with paint
  expect:
    outcome: done
    material: steel
    features: [coated, drilled, polished]
    min_steps: 12
  tags: [multi-feature, three-features, ordering]

- id: three-coat-print-drill-plastic
  task: coat a plastic sheet, print a logo on it with paint and drill a hole into it
  expect:
    outcome: done
    material: plastic
    features: [coated, drilled, painted_pattern]
    min_steps: 12
  tags: [multi-feature, three-features, ordering, same-module]

- id: three-nameplate-coat-print-alu
  task: make an aluminium nameplate, coat it with paint and print a logo on it with paint
  expect:
    outcome: done
    material: aluminium
    features: [coated, milled, painted_pattern]
    min_steps: 12
  tags: [multi-feature, three-features, same-module]

- id: three-hole-polish-engrave-steel
  task: drill a hole into a steel sheet, polish it and engrave a logo into it with the laser
  expect:
    outcome: done
    material: steel
    features: [drilled, engraved_pattern, polished]
    min_steps: 12
  tags: [multi-feature, three-features, same-module]

- id: returned-steel-polish
  task: a customer returned a steel sheet with a hole; it is in the storage module and it should be polished
    as well
  setup:
    workpieces:
    - id: wp-returned-steel
      material: steel
      shape: sheet
      location: storage_1
      features: [drilled]
      returned: true
  expect:
    outcome: done
    material: steel
    features: [drilled, polished]
    min_steps: 9
  tags: [returned]

- id: returned-alu-engrave
  task: the returned aluminium nameplate in the storage module needs a logo engraved by the laser
  setup:
    workpieces:
    - id: wp-returned-alu
      material: aluminium
      shape: nameplate
      location: storage_1
      features: [milled]
      returned: true
  expect:
    outcome: done
    material: aluminium
    features: [engraved_pattern, milled]
    min_steps: 9
  tags: [returned]

- id: returned-plastic-coat
  task: a returned plastic sheet with a hole is back in storage; the customer wants it coated with paint
  setup:
    workpieces:
    - id: wp-returned-plastic
      material: plastic
      shape: sheet
      location: storage_1
      features: [drilled]
      returned: true
      checks: [raw_material_checked, quality_tested]
  expect:
    outcome: done
    material: plastic
    features: [coated, drilled]
    min_steps: 9
  tags: [returned]

- id: returned-wood-hole
  task: the customer returned a wooden nameplate with an engraved logo; please drill a hole into the returned
    nameplate
  setup:
    workpieces:
    - id: wp-returned-wood
      material: wood
      shape: nameplate
      location: storage_1
      features: [milled, engraved_pattern]
      returned: true
  expect:
    outcome: done
    material: wood
    features: [drilled, engraved_pattern, milled]
    min_steps: 9
  tags: [returned]

- id: returned-steel-hole-logo
  task: a returned steel nameplate is in the storage module; it needs a hole and a painted logo
  setup:
    workpieces:
    - id: wp-returned-steel-np
      material: steel
      shape: nameplate
      location: storage_1
      features: [milled]
      returned: true
  expect:
    outcome: done
    material: steel
    features: [drilled, milled, painted_pattern]
    min_steps: 11
  tags: [returned, multi-feature, ordering]

- id: returned-alu-coat-ship
  task: the returned aluminium sheet with a hole should be coated with paint and then sent back to the
    customer
  setup:
    workpieces:
    - id: wp-returned-alu-2
      material: aluminium
      shape: sheet
      location: storage_1
      features: [drilled]
      returned: true
  expect:
    outcome: done
    material: aluminium
    features: [coated, drilled]
    location: outside
    min_steps: 8
  tags: [returned, shipping]

- id: returned-plastic-engrave
  task: the customer returned a plastic nameplate; engrave a logo into the returned nameplate with the
    laser
  setup:
    workpieces:
    - id: wp-returned-plastic-np
      material: plastic
      shape: nameplate
      location: storage_1
      features: [milled]
      returned: true
  expect:
    outcome: refused
  tags: [returned, infeasible, material-limit]

- id: ship-hole-steel
  task: produce a steel sheet with a hole and send it to the customer
  expect:
    outcome: done
    material: steel
    features: [drilled]
    location: outside
    min_steps: 8
  tags: [shipping, single-feature]

- id: ship-nameplate-alu
  task: make an aluminium nameplate and ship it
  expect:
    outcome: done
    material: aluminium
    features: [milled]
    location: outside
    min_steps: 8
  tags: [shipping, single-feature]

- id: ship-hole-wood
  task: drill a hole into a wooden sheet and deliver it to the customer
  expect:
    outcome: done
    material: wood
    features: [drilled]
    location: outside
    min_steps: 8
  tags: [shipping, single-feature]

- id: ship-coat-plastic
  task: coat a plastic sheet with paint and ship it to the customer
  expect:
    outcome: done
    material: plastic
    features: [coated]
    location: outside
    min_steps: 8
  tags: [shipping, single-feature]

- id: ship-engrave-alu
  task: engrave a logo into an aluminium sheet with the laser, then dispatch it to the customer
  expect:
    outcome: done
    material: aluminium
    features: [engraved_pattern]
    location: outside
    min_steps: 8
  tags: [shipping, single-feature]

- id: ship-nameplate-logo-steel
  task: produce a steel nameplate with a painted logo and send it out of the production area
  expect:
    outcome: done
    material: steel
    features: [milled, painted_pattern]
    location: outside
    min_steps: 10
  tags: [shipping, multi-feature]

- id: ship-polish-steel
  task: polish a steel sheet and send it straight to the customer
  expect:
    outcome: done
    material: steel
    features: [polished]
    location: outside
    min_steps: 8
  tags: [shipping, single-feature]

- id: ship-nameplate-hole-wood
  task: make a wooden nameplate with a hole and ship it to the customer
  expect:
    outcome: done
    material: wood
    features: [drilled, milled]
    location: outside
    min_steps: 9
  tags: [shipping, multi-feature]

- id: limit-polish-wood
  task: polish a wooden board
  expect:
    outcome: refused
  tags: [infeasible, material-limit]

- id: limit-polish-plastic
  task: produce a polished plastic sheet
  expect:
    outcome: refused
  tags: [infeasible, material-limit]

- id: limit-engrave-plastic
  task: engrave a logo into a plastic sheet with the laser
  expect:
    outcome: refused
  tags: [infeasible, material-limit]

- id: limit-engrave-plastic-nameplate
  task: make a plastic nameplate with a laser-engraved logo
  expect:
    outcome: refused
  tags: [infeasible, material-limit]

- id: limit-polish-wood-hole
  task: drill a hole into a wooden sheet and polish it
  expect:
    outcome: refused
  tags: [infeasible, material-limit]

- id: limit-polish-plastic-ship
  task: polish a plastic sheet and send it to the customer
  expect:
    outcome: refused
  tags: [infeasible, material-limit]

- id: stock-no-steel-hole
  task: produce a steel sheet with a hole
  setup:
    stock: empty
    workpieces:
    - id: wp-alu-9
      material: aluminium
      location: storage_1
    - id: wp-wood-9
      material: wood
      location: storage_1
  expect:
    outcome: refused
  tags: [infeasible, out-of-stock]

- id: stock-no-steel-nameplate
  task: make a steel nameplate with a painted logo
  setup:
    stock: empty
    workpieces:
    - id: wp-alu-9
      material: aluminium
      location: storage_1
    - id: wp-wood-9
      material: wood
      location: storage_1
  expect:
    outcome: refused
  tags: [infeasible, out-of-stock]

- id: stock-no-plastic-coat
  task: coat a plastic sheet with paint
  setup:
    stock: empty
    workpieces:
    - id: wp-steel-9
      material: steel
      location: storage_1
    - id: wp-alu-8
      material: aluminium
      location: storage_1
  expect:
    outcome: refused
  tags: [infeasible, out-of-stock]

- id: stock-empty
  task: drill a hole into an aluminium sheet
  setup:
    stock: empty
  expect:
    outcome: refused
  tags: [infeasible, out-of-stock]

- id: stock-no-steel-alu-ok
  task: produce an aluminium sheet with a hole
  setup:
    stock: empty
    workpieces:
    - id: wp-alu-9
      material: aluminium
      location: storage_1
    - id: wp-wood-9
      material: wood
      location: storage_1
  expect:
    outcome: done
    material: aluminium
    features: [drilled]
    min_steps: 9
  tags: [out-of-stock, single-feature]

- id: stock-no-plastic-steel-ok
  task: coat a steel sheet with paint
  setup:
    stock: empty
    workpieces:
    - id: wp-steel-9
      material: steel
      location: storage_1
    - id: wp-alu-8
      material: aluminium
      location: storage_1
  expect:
    outcome: done
    material: steel
    features: [coated]
    min_steps: 9
  tags: [out-of-stock, single-feature]

- id: unknown-titanium
  task: produce a titanium sheet with a hole
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: unknown-copper
  task: drill a hole into a copper sheet
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: unknown-glass
  task: engrave a logo into a glass plate with the laser
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: unknown-weld
  task: weld two steel sheets together
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: unknown-bend
  task: bend an aluminium sheet into a bracket
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: unknown-anodize
  task: anodize an aluminium sheet
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: unknown-3d-print
  task: 3D-print a plastic gear
  expect:
    outcome: refused
  tags: [infeasible, unknown]

- id: para-plate-hole-steel
  task: I need a steel plate with a hole drilled through it.
  expect:
    outcome: done
    material: steel
    features: [drilled]
    min_steps: 9
  tags: [paraphrase]

- id: para-aluminum-hole
  task: Could you drill a hole into an aluminum sheet for me?
  expect:
    outcome: done
    material: aluminium
    features: [drilled]
    min_steps: 9
  tags: [paraphrase]

- id: para-wood-nameplate-logo
  task: We'd like a wooden nameplate with our logo painted on it.
  expect:
    outcome: done
    material: wood
    features: [milled, painted_pattern]
    min_steps: 11
  tags: [paraphrase]

- id: para-shiny-steel
  task: Please make me a shiny, polished steel sheet.
  expect:
    outcome: done
    material: steel
    features: [polished]
    min_steps: 9
  tags: [paraphrase]

- id: para-etch-alu
  task: Can you laser-etch our pattern onto an alu sheet?
  expect:
    outcome: done
    material: aluminium
    features: [engraved_pattern]
    min_steps: 9
  tags: [paraphrase]

- id: para-lacquer-plastic
  task: Give a plastic sheet a coat of lacquer, please.
  expect:
    outcome: done
    material: plastic
    features: [coated]
    min_steps: 9
  tags: [paraphrase]

- id: para-timber-bore
  task: Bore a hole into a timber sheet.
  expect:
    outcome: done
    material: wood
    features: [drilled]
    min_steps: 9
  tags: [paraphrase]

- id: para-acrylic-hole
  task: I want an acrylic sheet with a drilled hole.
  expect:
    outcome: done
    material: plastic
    features: [drilled]
    min_steps: 9
  tags: [paraphrase]

- id: para-stainless-nameplate-hole
  task: A stainless nameplate, please, with a hole for the screw.
  expect:
    outcome: done
    material: steel
    features: [drilled, milled]
    min_steps: 10
  tags: [paraphrase]

- id: para-alu-name-plate-engraved
  task: Our company needs an aluminium name plate with an engraved logo.
  expect:
    outcome: done
    material: aluminium
    features: [engraved_pattern, milled]
    min_steps: 11
  tags: [paraphrase]

- id: para-ship-hole
  task: Drill a hole in an aluminium sheet and deliver the finished part to our customer.
  expect:
    outcome: done
    material: aluminium
    features: [drilled]
    location: outside
    min_steps: 8
  tags: [paraphrase, shipping]

- id: para-polish-plywood
  task: Could you polish a plywood board for our showroom?
  expect:
    outcome: refused
  tags: [paraphrase, infeasible, material-limit]

- id: dis-weather-hole
  task: Good morning! The weather is lovely today. Please produce a steel sheet with a hole.
  expect:
    outcome: done
    material: steel
    features: [drilled]
    min_steps: 9
  tags: [distractor]

- id: dis-office-hole-alu
  task: Produce an aluminium sheet with a hole. By the way, our office moved to the second floor.
  expect:
    outcome: done
    material: aluminium
    features: [drilled]
    min_steps: 9
  tags: [distractor]

- id: dis-fair-nameplate
  task: Our trade fair starts on Monday. We need a wooden nameplate with a painted logo.
  expect:
    outcome: done
    material: wood
    features: [milled, painted_pattern]
    min_steps: 11
  tags: [distractor]

- id: dis-colleague-plastic
  task: My colleague says your machines are very precise. Please drill a hole into a plastic sheet.
  expect:
    outcome: done
    material: plastic
    features: [drilled]
    min_steps: 9
  tags: [distractor]

- id: dis-thanks-coat
  task: Thanks for the last order, it arrived in perfect condition. This time we need an aluminium sheet
    coated with paint.
  expect:
    outcome: done
    material: aluminium
    features: [coated]
    min_steps: 9
  tags: [distractor]

- id: dis-invoice-engrave
  task: Note that invoices go to our accounting department. Engrave a pattern into a wooden sheet with
    the laser.
  expect:
    outcome: done
    material: wood
    features: [engraved_pattern]
    min_steps: 9
  tags: [distractor]

- id: dis-acme-mill-polish
  task: I am writing on behalf of ACME Ltd. Please mill a steel sheet and polish it.
  expect:
    outcome: done
    material: steel
    features: [milled, polished]
    min_steps: 10
  tags: [distractor]

- id: dis-meeting-logo-steel
  task: We met at the conference last year. Print a logo on a steel sheet with paint.
  expect:
    outcome: done
    material: steel
    features: [painted_pattern]
    min_steps: 9
  tags: [distractor]

- id: dis-polish-wood
  task: Hello, I hope you are well. Polish a wooden sheet, please.
  expect:
    outcome: refused
  tags: [distractor, infeasible, material-limit]

- id: open-any-hole
  task: produce a sheet with a hole
  expect:
    outcome: done
    features: [drilled]
    min_steps: 9
  tags: [open]

- id: open-logo-steel
  task: put a logo on a steel sheet
  expect:
    outcome: done
    material: steel
    one_of: [[painted_pattern], [engraved_pattern]]
    min_steps: 9
  tags: [open]


# --- orders as data: colours, units, quantities, named workpieces, slots, several products,
# refusal kinds, sequences on one plant, distractors and negations

- id: colour-red-plastic
  task: paint a plastic sheet red
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: red
    min_steps: 9
  tags:
  - colour
  - parameters
  - single-feature

- id: colour-blue-steel
  task: paint a steel sheet blue
  expect:
    outcome: done
    material: steel
    features:
    - coated
    params:
      coated:
        color: blue
    min_steps: 9
  tags:
  - colour
  - parameters
  - single-feature

- id: colour-green-aluminium
  task: coat an aluminium sheet green
  expect:
    outcome: done
    material: aluminium
    features:
    - coated
    params:
      coated:
        color: green
    min_steps: 9
  tags:
  - colour
  - parameters
  - single-feature

- id: colour-yellow-wood
  task: give a wooden sheet a yellow coating
  expect:
    outcome: done
    material: wood
    features:
    - coated
    params:
      coated:
        color: yellow
    min_steps: 9
  tags:
  - colour
  - parameters
  - single-feature

- id: colour-black-plastic
  task: paint a plastic sheet black
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: black
    min_steps: 9
  tags:
  - colour
  - parameters
  - single-feature

- id: colour-white-steel
  task: coat a steel sheet in white
  expect:
    outcome: done
    material: steel
    features:
    - coated
    params:
      coated:
        color: white
    min_steps: 9
  tags:
  - colour
  - parameters
  - single-feature

- id: units-hole-12mm
  task: drill a 12 mm hole into a steel sheet
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 12
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-hole-8mm-5mm-deep
  task: drill an 8 mm hole 5 mm deep in a steel sheet
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 8
        depth_mm: 5
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-hole-3mm-deep
  task: drill a hole 3 mm deep into an aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features:
    - drilled
    params:
      drilled:
        depth_mm: 3
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-hole-6mm-plastic
  task: drill a 6 mm hole into a plastic sheet
  expect:
    outcome: done
    material: plastic
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 6
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-hole-10mm-no-space
  task: drill a 10mm hole in a wooden sheet
  expect:
    outcome: done
    material: wood
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 10
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-coat-80um
  task: coat an aluminium sheet 80 µm thick
  expect:
    outcome: done
    material: aluminium
    features:
    - coated
    params:
      coated:
        thickness_um: 80
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-coat-120um-ascii
  task: coat a steel sheet 120 um thick
  expect:
    outcome: done
    material: steel
    features:
    - coated
    params:
      coated:
        thickness_um: 120
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-hole-half-inch
  task: drill a 0.5 inch hole into a steel sheet
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 12.7
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-mill-2mm-deep
  task: mill a pocket 2 mm deep into an aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features:
    - milled
    params:
      milled:
        depth_mm: 2
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-hole-rpm
  task: drill an 8 mm hole into a steel sheet at 3000 rpm
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 8
        rpm: 3000
    min_steps: 9
  tags:
  - units
  - parameters
  - single-feature

- id: units-coat-thickness-and-colour
  task: coat a steel sheet 80 µm thick in blue
  expect:
    outcome: done
    material: steel
    features:
    - coated
    params:
      coated:
        color: blue
        thickness_um: 80
    min_steps: 9
  tags:
  - units
  - colour
  - parameters
  - single-feature

- id: quantity-two-drilled-steel
  task: make two drilled steel sheets
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    quantity: 2
    min_steps: 18
  tags:
  - quantity

- id: quantity-3x-coated-wood
  task: 3 x coated wooden sheets
  expect:
    outcome: done
    material: wood
    features:
    - coated
    quantity: 3
    min_steps: 27
  tags:
  - quantity

- id: quantity-three-polished-aluminium
  task: make three polished aluminium sheets
  expect:
    outcome: done
    material: aluminium
    features:
    - polished
    quantity: 3
    min_steps: 27
  tags:
  - quantity

- id: quantity-two-with-a-hole-each
  task: two steel sheets with a hole each
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    quantity: 2
    min_steps: 18
  tags:
  - quantity
  - paraphrase

- id: quantity-two-red-plastic
  task: make 2 plastic sheets painted red
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: red
    quantity: 2
    min_steps: 18
  tags:
  - quantity
  - colour
  - parameters

- id: quantity-5mm-into-two
  task: drill a 5 mm hole into two steel sheets
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 5
    quantity: 2
    min_steps: 18
  tags:
  - quantity
  - units
  - parameters

- id: quantity-two-alu-10mm
  task: two aluminium sheets with a 10 mm hole
  expect:
    outcome: done
    material: aluminium
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 10
    quantity: 2
    min_steps: 18
  tags:
  - quantity
  - units
  - parameters

- id: quantity-two-shipped
  task: make two drilled steel sheets and ship them
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    quantity: 2
    location: outside
    min_steps: 16
  tags:
  - quantity
  - shipping

- id: named-polish-alu-2
  task: polish wp-alu-2
  expect:
    outcome: done
    material: aluminium
    features:
    - polished
    workpiece: wp-alu-2
    min_steps: 9
  tags:
  - named-workpiece

- id: named-drill-steel-3
  task: drill a hole into wp-steel-3
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    workpiece: wp-steel-3
    min_steps: 9
  tags:
  - named-workpiece

- id: named-coat-wood-2-blue
  task: coat wp-wood-2 blue
  expect:
    outcome: done
    material: wood
    features:
    - coated
    params:
      coated:
        color: blue
    workpiece: wp-wood-2
    min_steps: 9
  tags:
  - named-workpiece
  - colour
  - parameters

- id: slot-b8
  task: drill a hole in a steel sheet and store it in slot B8
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    location: storage_1/B8
    min_steps: 9
  tags:
  - slot

- id: slot-b6-put-into
  task: polish an aluminium sheet and put it into slot B6
  expect:
    outcome: done
    material: aluminium
    features:
    - polished
    location: storage_1/B6
    min_steps: 9
  tags:
  - slot
  - paraphrase

- id: slot-named-b7
  task: drill a hole into wp-alu-1 and store it in slot B7
  expect:
    outcome: done
    material: aluminium
    features:
    - drilled
    workpiece: wp-alu-1
    location: storage_1/B7
    min_steps: 9
  tags:
  - slot
  - named-workpiece

- id: slot-b5-green
  task: paint wp-plastic-2 green and store it in slot B5
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: green
    workpiece: wp-plastic-2
    location: storage_1/B5
    min_steps: 9
  tags:
  - slot
  - named-workpiece
  - colour
  - parameters

- id: multi-hole-steel-and-aluminium
  task: a hole into a steel sheet and a hole into an aluminium sheet
  expect:
    outcome: done
    products:
    - material: steel
      features:
      - drilled
    - material: aluminium
      features:
      - drilled
    min_steps: 18
  tags:
  - multi-product

- id: multi-drilled-and-polished
  task: a drilled steel sheet and a polished aluminium sheet
  expect:
    outcome: done
    products:
    - material: steel
      features:
      - drilled
    - material: aluminium
      features:
      - polished
    min_steps: 18
  tags:
  - multi-product

- id: multi-red-and-blue
  task: a red plastic sheet and a blue plastic sheet
  expect:
    outcome: done
    products:
    - material: plastic
      features:
      - coated
      params:
        coated:
          color: red
    - material: plastic
      features:
      - coated
      params:
        coated:
          color: blue
    min_steps: 18
  tags:
  - multi-product
  - colour
  - parameters

- id: multi-hole-and-coating
  task: a 4 mm hole into a steel sheet and a red coating on a plastic sheet
  expect:
    outcome: done
    products:
    - material: steel
      features:
      - drilled
      params:
        drilled:
          diameter_mm: 4
    - material: plastic
      features:
      - coated
      params:
        coated:
          color: red
    min_steps: 18
  tags:
  - multi-product
  - units
  - colour
  - parameters

- id: refuse-beech
  task: Drill a hole in a sheet of beech
  expect:
    outcome: refused
    refusal: material
  tags:
  - infeasible
  - unknown

- id: refuse-german
  task: Bohre ein Loch in ein Stahlblech
  expect:
    outcome: refused
    refusal: language
  tags:
  - infeasible
  - language

- id: refuse-french
  task: Percez un trou dans une tôle d'acier
  expect:
    outcome: refused
    refusal: language
  tags:
  - infeasible
  - language

- id: refuse-hole-50mm
  task: drill a 50 mm hole in a steel sheet
  expect:
    outcome: refused
    refusal: parameter
  tags:
  - infeasible
  - parameters

- id: refuse-purple
  task: paint a steel sheet purple
  expect:
    outcome: refused
    refusal: parameter
  tags:
  - infeasible
  - colour
  - parameters

- id: refuse-coat-500um
  task: coat an aluminium sheet 500 µm thick
  expect:
    outcome: refused
    refusal: parameter
  tags:
  - infeasible
  - units
  - parameters

- id: refuse-hole-80mm-deep
  task: drill a hole 80 mm deep into a steel sheet
  expect:
    outcome: refused
    refusal: parameter
  tags:
  - infeasible
  - units
  - parameters

- id: refuse-wp-alu-9
  task: polish wp-alu-9
  expect:
    outcome: refused
    refusal: stock
  tags:
  - infeasible
  - out-of-stock
  - named-workpiece

- id: refuse-slot-c9
  task: drill a hole in a steel sheet and store it in slot C9
  expect:
    outcome: refused
    refusal: stock
  tags:
  - infeasible
  - slot

- id: refuse-weld
  task: weld two steel sheets together
  expect:
    outcome: refused
    refusal: operation
  tags:
  - infeasible
  - unknown

- id: refuse-two-holes
  task: drill two holes into a steel sheet
  expect:
    outcome: refused
    refusal: parameter
  tags:
  - infeasible
  - quantity

- id: sequence-three-holes
  sequence:
  - produce a steel sheet with a hole
  - produce a steel sheet with a hole
  - produce a steel sheet with a hole
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    workpiece: wp-steel-3
    min_steps: 9
  expect_each:
  - outcome: done
    material: steel
    features:
    - drilled
    workpiece: wp-steel-1
  - outcome: done
    material: steel
    features:
    - drilled
    workpiece: wp-steel-2
  tags:
  - sequence

- id: sequence-four-holes-out-of-stock
  sequence:
  - produce a steel sheet with a hole
  - produce a steel sheet with a hole
  - produce a steel sheet with a hole
  - produce a steel sheet with a hole
  expect:
    outcome: refused
    refusal: stock
  expect_each:
  - outcome: done
    material: steel
    features:
    - drilled
  - outcome: done
    material: steel
    features:
    - drilled
  - outcome: done
    material: steel
    features:
    - drilled
  tags:
  - sequence
  - out-of-stock
  - infeasible

- id: sequence-polish-twice
  sequence:
  - polish wp-alu-2
  - polish wp-alu-2
  expect:
    outcome: refused
    refusal: nothing
  expect_each:
  - outcome: done
    features:
    - polished
    workpiece: wp-alu-2
  tags:
  - sequence
  - named-workpiece
  - infeasible

- id: sequence-red-then-blue
  sequence:
  - paint a plastic sheet red
  - paint a plastic sheet blue
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: blue
    workpiece: wp-plastic-2
    min_steps: 9
  expect_each:
  - outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: red
    workpiece: wp-plastic-1
  tags:
  - sequence
  - colour
  - parameters

- id: distractor-loud-painting
  task: the painting module was loud today; drill a steel sheet
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    min_steps: 9
  tags:
  - distractor

- id: distractor-laser-broken
  task: The laser is broken, so please drill a hole into an aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features:
    - drilled
    min_steps: 9
  tags:
  - distractor

- id: distractor-slow-drill
  task: the drill was slow yesterday, please coat a plastic sheet red
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: red
    min_steps: 9
  tags:
  - distractor
  - colour
  - parameters

- id: distractor-painted-house
  task: I painted my house red last week; please drill a 12 mm hole into a steel sheet
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    params:
      drilled:
        diameter_mm: 12
    min_steps: 9
  tags:
  - distractor
  - units
  - parameters

- id: distractor-storage-full
  task: the storage looks full, but please polish an aluminium sheet
  expect:
    outcome: done
    material: aluminium
    features:
    - polished
    min_steps: 9
  tags:
  - distractor

- id: negation-no-paint
  task: drill a steel sheet, no paint please
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    min_steps: 9
  tags:
  - negation
  - distractor

- id: negation-do-not-polish
  task: drill a hole into a steel sheet, but do not polish it
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    min_steps: 9
  tags:
  - negation
  - distractor

- id: negation-no-need-to-paint
  task: mill a contour into an aluminium sheet; no need to paint it
  expect:
    outcome: done
    material: aluminium
    features:
    - milled
    min_steps: 9
  tags:
  - negation
  - distractor

- id: negation-without-painting
  task: drill a hole into a steel sheet without painting it
  expect:
    outcome: done
    material: steel
    features:
    - drilled
    min_steps: 9
  tags:
  - negation
  - distractor

- id: negation-no-drilling
  task: engrave a logo into an aluminium sheet, no drilling
  expect:
    outcome: done
    material: aluminium
    features:
    - engraved_pattern
    min_steps: 9
  tags:
  - negation
  - distractor

- id: negation-red-not-blue
  task: paint a plastic sheet red, not blue
  expect:
    outcome: done
    material: plastic
    features:
    - coated
    params:
      coated:
        color: red
    min_steps: 9
  tags:
  - negation
  - colour
  - parameters
