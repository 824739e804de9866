/* BrakeSupervisor: the supervisor's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

typedef struct {
    double stopped_at; /* s, when the smart brake first saw the disc stuck (valid when stopped) */
    double integral; /* N.m, the torque feedback's correction of the command */
    int stopped;
} ModelState;

#endif
