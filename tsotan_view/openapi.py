"""The OpenAPI 3.1 document of the console's HTTP API (served at ``/api/openapi.json``)."""

from __future__ import annotations

from tsotan_dist.protocol import CANCEL_STATUSES

from .model import ROBOT_STATES, TASK_STATES

CELL = {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 2, "maxItems": 2,
        "description": "[x, y]: column and row of a map cell"}
NULLABLE_INT = {"type": ["integer", "null"]}
ERROR = {"type": "object", "properties": {"error": {"type": "string"}}, "required": ["error"]}


def _ref(name: str) -> dict:
    return {"$ref": f"#/components/schemas/{name}"}


def _json_body(schema: dict, description: str) -> dict:
    return {"description": description, "content": {"application/json": {"schema": schema}}}


def _errors(*codes: int) -> dict:
    words = {400: "a malformed request", 401: "no valid token", 403: "not allowed (the write token is needed, "
             "or the request came from another origin)", 404: "no such task", 409: "the task was done already",
             413: "body too large", 421: "the Host is not one this view serves",
             422: "the coordinator rejected the task", 502: "the coordinator's reply could not be read",
             503: "the console cannot write (no submitter credential)",
             504: "no coordinator answered"}
    return {str(code): _json_body(_ref("Error"), words[code]) for code in codes}


def document() -> dict:
    task_in = {"type": "object", "description": "one task: {x, y} or {cell} or {errands: [cell, ...]} (an errand "
               "chain, visited in order); id optional",
               "properties": {"x": {"type": "integer", "minimum": 0}, "y": {"type": "integer", "minimum": 0},
                              "cell": CELL, "errands": {"type": "array", "items": CELL, "minItems": 1},
                              "id": {"type": "string", "pattern": "^[A-Za-z0-9_-]+$"}}}
    reply = {"type": "object", "required": ["status"], "properties": {
        "status": {"enum": ["accepted", "rejected"]}, "id": {"type": ["string", "null"]},
        "cell": {"oneOf": [CELL, {"type": "null"}]}, "reason": {"type": ["string", "null"]},
        "errands": {"type": "array", "items": CELL, "description": "an errand chain: every errand, in order"}}}
    task = {"type": "object", "required": ["id", "state"], "properties": {
        "id": {"type": "string"}, "cell": {"oneOf": [CELL, {"type": "null"}]}, "state": {"enum": list(TASK_STATES)},
        "robot": {"type": ["string", "null"], "description": "assigned to, or done by"},
        "released_at": NULLABLE_INT, "ended_at": {**NULLABLE_INT, "description": "done or cancelled at"},
        "reason": {"type": ["string", "null"], "description": "why it was rejected"},
        "errands": {"type": "array", "items": CELL, "description": "an errand chain: every errand, in order"},
        "reached": {"type": "integer", "description": "an errand chain: how many errands are reached"},
        "estimated_finish": {**NULLABLE_INT, "description": "an assigned task: the timestep its robot is done "
                                                             "with it, read off its route (see estimate)"},
        "estimate": {"enum": ["plan", "at_least", None], "description": "plan: its robot's plan in force reaches "
                     "it then; at_least: the plan ends first, and the rest is at least the grid distance at the "
                     "robot's speed"}}}
    robot = {"type": "object", "required": ["id", "state"], "properties": {
        "id": {"type": "string"}, "state": {"enum": list(ROBOT_STATES)}, "cell": {"oneOf": [CELL, {"type": "null"}]},
        "tasks": {"type": "array", "items": {"type": "string"}, "description": "tasks assigned to it"},
        "plan": {"type": "array", "items": CELL, "description": "its planned cells from now on"},
        "last_report_t": NULLABLE_INT, "failed_at": NULLABLE_INT,
        "route": {"type": "array", "items": {"type": "string"}, "description": "its assigned tasks in the order "
                  "of their estimated finish (as GET /api/tasks gives it)"},
        "current_task": {"type": ["string", "null"], "description": "the first task of its route"},
        "rejoined_at": {**NULLABLE_INT, "description": "when it last came back after a failure"}}}
    counts = {"type": "object", "additionalProperties": {"type": "integer"}}
    mission = {"type": "object", "required": ["mission", "t"], "properties": {
        "mission": {"type": "string"}, "mode": {"enum": ["live", "replay"]}, "t": {"type": "integer"},
        "over": {"type": ["string", "null"]}, "joined_at": NULLABLE_INT, "robots": counts, "tasks": counts,
        "J": {"type": ["number", "null"]}, "omega": {"type": ["number", "null"]}, "gamma": {"type": ["number", "null"]},
        "gamma_omega": {"type": ["number", "null"]}, "status_t": NULLABLE_INT, "tick_s": {"type": ["number", "null"]},
        "can_write": {"type": "boolean"}}}
    cancel = {"type": "object", "required": ["status"], "properties": {
        "status": {"enum": list(CANCEL_STATUSES)}, "id": {"type": ["string", "null"]},
        "reason": {"type": ["string", "null"]}, "t": NULLABLE_INT}}
    read = [{"token": []}]
    return {
        "openapi": "3.1.0",
        "info": {"title": "tsotan-dist console", "version": "1",
                 "description": "Submit, cancel, list and watch the tasks and robots of a live mission "
                                "(docs/view.md). Reading needs the read token, writing the write token."},
        "components": {
            "securitySchemes": {"token": {"type": "http", "scheme": "bearer",
                                          "description": "the token of the URL tsotan printed (or ?token=, or "
                                                         "the page's cookie)"}},
            "schemas": {"Error": ERROR, "TaskIn": task_in, "TaskReply": reply, "Task": task, "Robot": robot,
                        "Mission": mission, "CancelReply": cancel}},
        "security": read,
        "paths": {
            "/api/mission": {"get": {"summary": "counts, J, Ω, γ·Ω, clock", "operationId": "getMission",
                                     "responses": {"200": _json_body(_ref("Mission"), "the mission now"),
                                                   **_errors(401, 403, 421)}}},
            "/api/tasks": {
                "get": {"summary": "every task, optionally only some states", "operationId": "listTasks",
                        "parameters": [{"name": "state", "in": "query", "required": False,
                                        "description": "comma-separated states", "schema": {"type": "string"}}],
                        "responses": {"200": _json_body({"type": "object", "properties": {
                            "t": {"type": "integer"}, "tasks": {"type": "array", "items": _ref("Task")}}},
                            "the tasks"), **_errors(400, 401, 403, 421)}},
                "post": {"summary": "submit one task, or a batch (a list, or {tasks: [...]})",
                         "operationId": "submitTasks",
                         "requestBody": {"required": True, "content": {"application/json": {"schema": {"oneOf": [
                             _ref("TaskIn"), {"type": "array", "items": _ref("TaskIn"), "maxItems": 1000},
                             {"type": "object", "required": ["tasks"], "properties": {
                                 "tasks": {"type": "array", "items": _ref("TaskIn"), "maxItems": 1000}}}]}}}},
                         "responses": {"201": _json_body(_ref("TaskReply"), "one task, accepted"),
                                       "200": _json_body({"type": "object", "properties": {"replies": {
                                           "type": "array", "items": _ref("TaskReply")}}}, "a batch: each reply"),
                                       "422": _json_body(_ref("TaskReply"), "one task, rejected (with the reason)"),
                                       **_errors(400, 401, 403, 413, 421, 502, 503, 504)}}},
            "/api/tasks/{task_id}": {"delete": {
                "summary": "cancel a task", "operationId": "cancelTask",
                "parameters": [{"name": "task_id", "in": "path", "required": True, "schema": {"type": "string"}}],
                "responses": {"200": _json_body(_ref("CancelReply"), "cancelled (now or before)"),
                              "404": _json_body(_ref("CancelReply"), "no such task (or a rejected one)"),
                              "409": _json_body(_ref("CancelReply"), "done before it could be cancelled"),
                              **_errors(400, 401, 403, 421, 503, 504)}}},
            "/api/robots": {"get": {"summary": "every robot: state, cell, tasks, plan, last report",
                                    "operationId": "listRobots",
                                    "responses": {"200": _json_body({"type": "object", "properties": {
                                        "t": {"type": "integer"}, "robots": {"type": "array", "items": _ref("Robot")}}},
                                        "the robots"), **_errors(401, 403, 421)}}},
            "/api/events": {"get": {"summary": "server-sent events: the last events kept, then each new one "
                                               "(robot failed/rejoined, task accepted/completed/rejected/"
                                               "cancelled, notices, mission over)",
                                    "operationId": "streamEvents",
                                    "parameters": [{"name": "after", "in": "query", "required": False,
                                                    "description": "only events with a larger seq",
                                                    "schema": {"type": "integer"}}],
                                    "responses": {"200": {"description": "an event stream",
                                                          "content": {"text/event-stream": {
                                                              "schema": {"type": "string"}}}},
                                                  **_errors(401, 403, 421)}}},
            "/api/openapi.json": {"get": {"summary": "this document", "operationId": "openapi",
                                          "responses": {"200": _json_body({"type": "object"}, "OpenAPI 3.1")}}},
        },
    }
