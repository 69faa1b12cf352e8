"""The paper's texts (Xia et al. 2023, Tables 2 and 3), verbatim."""

# ruff: noqa: E501

TABLE2_COMPLETION = """{(S1) – (T1) – (P2) – (T1) – (I3) – (T1) – (S2)}
Explanation:
(S1) retrieve the wood nameplate from storage module.
(T1) transport the workpiece from storage module to painting module.
(P2) print the customer logo on the backside of the nameplate with paint.
(T1) transport the material back to the inspection module.
(I3) test the quality of the material to ensure the final product meets the desired specifications.
(T1) transport the material back to storage module to store the final product."""

TABLE2_CORRECTED = """{(S1) – (T1) – (I2) – (T1) – (P2) – (T1) – (I3) – (T1) – (S2)}
Explanation:
(S1) retrieve the returned wood nameplate from storage module.
(T1) transport the workpiece from storage module to inspection module.
(I2) check the faulty material before it is reprocessed.
(T1) transport the workpiece to the painting module.
(P2) print the customer logo on the backside of the nameplate with paint.
(T1) transport the material back to the inspection module.
(I3) test the quality of the material to ensure the final product meets the desired specifications.
(T1) transport the material back to storage module to store the final product."""

_URL = "http://129.69.102.129:5010/robotino_7/functionalities/"

TABLE3_COMPLETION = (
    "To transport the workpiece from the storage module to the painting module, the following "
    "steps shall be executed:\n"
    f'(1) Move the transport robot to the storage module and dock it. Call the functionality "move_dock" using the URL "{_URL}move_dock" to move the robot to the storage module and dock it.\n'
    f'(2) Load the workpiece from the storage module onto the transport robot. Call the functionality "load" using the URL "{_URL}load" to load the workpiece onto the robot.\n'
    f'(3) Undock the transport robot from the storage module. Call the functionality "undock" using the URL "{_URL}undock" to detach the robot from the storage module.\n'
    f'(4) Move the transport robot to the painting module and dock it. Call the functionality "move_dock" using the URL "{_URL}move_dock" to move the robot to the painting module and dock it.\n'
    f'(5) Unload the workpiece from the transport robot onto the painting module. Call the functionality "unload" using the URL "{_URL}unload" to unload the workpiece from the robot onto the painting module.'
)

TABLE3_JSON = (
    '[{"step": 1, "description": "Move the transport robot to the storage module and dock it", "action": "move_dock", "url": "http://129.69.102.129:5010/robotino_7/functionalities/move_dock"},'
    '{"step": 2, "description": "Load the workpiece from the storage module onto the transport robot", "action": "load", "url": "http://129.69.102.129:5010/robotino_7/functionalities/load"},'
    '{"step": 3, "description": "Undock the transport robot from the storage module", "action": "undock", "url": "http://129.69.102.129:5010/robotino_7/functionalities/undock"},'
    '{"step": 4, "description": "Move the transport robot to the painting module and dock it", "action": "move_dock", "url": "http://129.69.102.129:5010/robotino_7/functionalities/move_dock"},'
    '{"step": 5, "description": "Unload the workpiece from the transport robot onto the painting module", "action": "unload", "url": "http://129.69.102.129:5010/robotino_7/functionalities/unload"}]'
)
