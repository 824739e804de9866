/* Drivetrain: the model's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

typedef struct {
    int dir;    /* +1 slipping forward, -1 slipping backward, 0 stuck */
    int events; /* stick/slip transitions since initialization */
} ModelState;

#endif
