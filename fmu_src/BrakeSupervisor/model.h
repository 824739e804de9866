/* BrakeSupervisor: the supervisor's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

typedef struct {
    double stopped_at; /* s, when the smart brake first saw the disc stuck (valid when stopped) */
    double integral; /* N.m, the torque feedback's correction of the command */
    double landed_at, landed_speed; /* s and rad/s, when the landing reached its floor (valid when landed) */
    double shaped_at; /* s, when the last half period began (valid when shaping) */
    int stopped, landed, shaping;
} ModelState;

#endif
